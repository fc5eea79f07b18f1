"""planners.MechanismCache: built solvers are shared, results are not: a run on a cache that served
other runs before is bit-for-bit the run on a fresh cache (the environment and the studies share
one cache over many steps)."""

from __future__ import annotations

import json

import pytest

import planners
from planners import scenarios


@pytest.mark.parametrize("variant", ["P4", "P6"])
def test_a_used_cache_gives_the_fresh_caches_result(variant):
    problem = scenarios.get("compact", n_agents=3)
    lam = [1.0, 1.0, 10.0]
    fresh = planners.run(problem, lam, variant, cache=planners.MechanismCache())
    used = planners.MechanismCache()
    for before in ([3.0, 1.0, 1.0], [1.0, 0.3, 1.0], [1.0, 1.0, 9.0]):
        assert planners.run(problem, before, variant, cache=used).ok
    again = planners.run(problem, lam, variant, cache=used)
    assert fresh.ok and again.ok
    dump = lambda o: json.dumps(o.to_dict(include_timings=False), sort_keys=True)  # noqa: E731
    assert dump(again) == dump(fresh)
