"""Solvers built once per problem shape and reused across calls."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from cachetools import LRUCache

from planners.corridors.corridor_qp import CorridorQP, CorridorShape
from planners.corridors.joint_qp import JointCorridorQP, JointShape
from planners.stage1.nlp import CentralNLP, CentralShape
from planners.stage1.scp import CentralSCP

#: scenarios whose P6 reference range a cache keeps (least recently used dropped first)
REFERENCE_RANGES = 32
#: leave-one-out reference starts a cache keeps (one per scenario, agent and candidate order)
REFERENCE_STARTS = 256


class SolverCache:
    """Holds one built solver per shape, P6's reference ranges and the leave-one-out reference
    starts per scenario. Solvers keep no state between calls (every call passes its own initial
    guess) and a range or start depends on the scenario alone, so sharing a cache never changes a
    result."""

    def __init__(self) -> None:
        self._ranges: LRUCache = LRUCache(maxsize=REFERENCE_RANGES)
        self._starts: LRUCache = LRUCache(maxsize=REFERENCE_STARTS)
        self._central: dict[CentralShape, CentralNLP] = {}
        self._central_scp: dict[CentralShape, CentralSCP] = {}
        self._corridor: dict[CorridorShape, CorridorQP] = {}
        self._joint: dict[JointShape, JointCorridorQP] = {}

    def central(self, shape: CentralShape) -> CentralNLP:
        if shape not in self._central:
            self._central[shape] = CentralNLP(shape)
        return self._central[shape]

    def central_scp(self, shape: CentralShape) -> CentralSCP:
        if shape not in self._central_scp:
            self._central_scp[shape] = CentralSCP(shape)
        return self._central_scp[shape]

    def corridor(self, shape: CorridorShape) -> CorridorQP:
        if shape not in self._corridor:
            self._corridor[shape] = CorridorQP(shape)
        return self._corridor[shape]

    def joint(self, shape: JointShape) -> JointCorridorQP:
        if shape not in self._joint:
            self._joint[shape] = JointCorridorQP(shape)
        return self._joint[shape]

    def reference_range(self, key: str, build: Callable[[], Any]) -> Any:
        """The P6 range stored under ``key`` (:func:`planners.mechanism.strategyproof.range_key`), built by
        ``build()`` on a miss."""
        return _kept(self._ranges, key, build)

    def reference_start(self, key: str, build: Callable[[], Any]) -> Any:
        """The leave-one-out reference start stored under ``key``
        (:func:`planners.stage1.reference_starts.start_key`), built by ``build()`` on a miss."""
        return _kept(self._starts, key, build)

    def __len__(self) -> int:
        return len(self._central) + len(self._central_scp) + len(self._corridor) + len(self._joint)


def _kept(store: LRUCache, key: str, build: Callable[[], Any]) -> Any:
    """``store[key]``, built by ``build()`` and stored on a miss."""
    if key not in store:
        store[key] = build()
    return store[key]


_DEFAULT = SolverCache()


def default_cache() -> SolverCache:
    """The process-wide cache used when a caller passes none."""
    return _DEFAULT
