"""A bounded cache of mechanism outcomes keyed by (scenario, variant, reports, options).

The mechanism is deterministic, so a cached outcome is exactly what a re-run would return;
RL and best-response searches revisit the same report profiles often.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

import numpy as np
from cachetools import LRUCache

import planners


def problem_fingerprint(problem: planners.Problem) -> str:
    """A stable digest of everything that defines ``problem``."""
    text = json.dumps(planners.problem_to_dict(problem), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


class OutcomeCache:
    """LRU cache (cachetools) around :func:`planners.run` (``max_size = 0`` disables caching)."""

    def __init__(self, max_size: int = 256) -> None:
        self.max_size = max_size
        self._store: LRUCache[tuple, planners.Outcome] = LRUCache(maxsize=max(1, max_size))
        self._fingerprints: dict[int, tuple[planners.Problem, str]] = {}
        self.hits = 0
        self.misses = 0

    def _fingerprint(self, problem: planners.Problem) -> str:
        entry = self._fingerprints.get(id(problem))
        if entry is None or entry[0] is not problem:
            entry = (problem, problem_fingerprint(problem))
            if len(self._fingerprints) > 64:
                self._fingerprints.clear()
            self._fingerprints[id(problem)] = entry
        return entry[1]

    def run(
        self, problem: planners.Problem, multipliers: np.ndarray, variant: str, options: Mapping[str, Any]
    ) -> planners.Outcome:
        lam = planners.as_report_multipliers(multipliers, problem.n_agents)  # (N, 2): scalar == per-term key
        key = (self._fingerprint(problem), variant, lam.tobytes(), tuple(sorted(options.items())))
        outcome = self._store.get(key)  # a hit also marks the entry as recently used
        if outcome is not None:
            self.hits += 1
            return outcome
        self.misses += 1
        outcome = planners.run(problem, lam, variant, **options)
        if self.max_size > 0:
            self._store[key] = outcome
        return outcome

    def clear(self) -> None:
        self._store.clear()

    def __len__(self) -> int:
        return len(self._store)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_fingerprints"] = {}  # keyed by id(): meaningless in another process
        return state
