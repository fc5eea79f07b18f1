"""What mechanism runs reuse: built solvers, and the data that depends on a scenario alone."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any, TypeVar

from cachetools import LRUCache

#: scenarios whose P6 reference range a cache keeps (least recently used dropped first)
REFERENCE_RANGES = 32
#: leave-one-out reference starts a cache keeps (one per scenario, agent and candidate order)
REFERENCE_STARTS = 256

Solver = TypeVar("Solver")


class MechanismCache:
    """Holds one built solver per kind and shape (a solver class and the frozen shape it is built
    for), P6's reference ranges and the leave-one-out reference starts per scenario.

    Solvers keep no state between calls (every call passes its own initial guess) and a range or
    start depends on the scenario alone, so sharing a cache never changes a result. ``len`` is the
    number of built solvers.
    """

    def __init__(self) -> None:
        self._solvers: dict[tuple[Callable, Hashable], Any] = {}
        self._ranges: LRUCache = LRUCache(maxsize=REFERENCE_RANGES)
        self._starts: LRUCache = LRUCache(maxsize=REFERENCE_STARTS)

    def solver(self, kind: Callable[[Any], Solver], shape: Hashable) -> Solver:
        """The solver ``kind(shape)``, built on the first call for this kind and shape."""
        key = (kind, shape)
        if key not in self._solvers:
            self._solvers[key] = kind(shape)
        return self._solvers[key]

    def reference_range(self, key: str, build: Callable[[], Any]) -> Any:
        """The P6 range stored under ``key`` (:func:`planners.mechanism.strategyproof.range_key`),
        built by ``build()`` on a miss."""
        return _kept(self._ranges, key, build)

    def reference_start(self, key: str, build: Callable[[], Any]) -> Any:
        """The leave-one-out reference start stored under ``key``
        (:func:`planners.stage1.reference_starts.start_key`), built by ``build()`` on a miss."""
        return _kept(self._starts, key, build)

    def __len__(self) -> int:
        return len(self._solvers)


#: the name of :class:`MechanismCache` before it kept scenario data too (``planners.SolverCache``)
SolverCache = MechanismCache


def _kept(store: LRUCache, key: str, build: Callable[[], Any]) -> Any:
    """``store[key]``, built by ``build()`` and stored on a miss."""
    if key not in store:
        store[key] = build()
    return store[key]


_DEFAULT = MechanismCache()


def default_cache() -> MechanismCache:
    """The process-wide cache used when a caller passes none."""
    return _DEFAULT
