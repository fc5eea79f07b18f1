"""Resource bounds: memory does not grow over many consecutive steps of one environment,
and the built solvers are reused, not rebuilt or leaked.

One environment (compact(2), P4 with transfers, outcome cache off, so every step is a full
mechanism run) plays one long episode cycling through 20 report profiles. After a warm-up cycle
(which builds every solver the cycle needs), we measure, with ``gc.collect()`` before each reading:

- RSS from ``/proc/self/status`` (``VmRSS``);
- the number of Python objects the garbage collector tracks, and the live ``planners.Outcome``
  and ``casadi.Function`` instances;
- the size of the process-wide :class:`planners.MechanismCache`.

A step costs about 0.1-0.5 s (machine load), so 100 steps run under P4 (with the leave-one-out
pipelines) and the ``@pytest.mark.slow`` 1,000 steps under P1 (the same pipeline without the
leave-one-out runs, a third of the cost: 476 s of P4 steps on the loaded 2-core machine).
``test_the_probe_sees_a_leak`` shows the probe is sensitive.
"""

from __future__ import annotations

import copy
import gc
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import aam_vcg_env
import planners
from planners.cache import default_cache

STATUS = Path("/proc/self/status")
pytestmark = pytest.mark.skipif(not STATUS.exists(), reason="RSS is read from /proc/self/status (Linux)")

#: 20 report profiles (log grid over both agents): one cycle of the episode
PROFILES = [(a, b) for a in (0.01, 0.3, 1.0, 10.0, 100.0) for b in (0.05, 1.0, 20.0, 100.0)]
WARMUP = len(PROFILES)


def rss_bytes() -> int:
    for line in STATUS.read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS line")


def census() -> dict:
    gc.collect()
    objects = gc.get_objects()
    return {
        "rss": rss_bytes(),
        "objects": len(objects),
        "outcomes": sum(isinstance(o, planners.Outcome) for o in objects),
        "functions": sum(isinstance(o, ca.Function) for o in objects),
        "solvers": len(default_cache()),
    }


def play(env, steps: int, start: int = 0, keep: list | None = None) -> None:
    for k in range(start, start + steps):
        profile = PROFILES[k % len(PROFILES)]
        env.step({a: env.codec.to_action(m) for a, m in zip(env.agents, profile, strict=True)})
        assert env.last_outcome.status in (planners.Status.OK, planners.Status.PIVOT_FAILED)
        if keep is not None:  # a deliberate leak, for the probe's own test
            keep.append(copy.deepcopy(env.last_outcome))


def measure(steps: int, leak: bool = False, variant: str = "P4") -> tuple[dict, dict, aam_vcg_env.LandingParallelEnv]:
    env = aam_vcg_env.parallel_env(
        scenario="compact", n_agents=2, variant=variant, rounds=WARMUP + steps + 1, outcome_cache_size=0
    )
    env.reset(seed=0)
    play(env, WARMUP)
    before = census()
    kept: list | None = [] if leak else None
    play(env, steps, start=WARMUP, keep=kept)
    after = census()
    assert env.outcomes.misses == WARMUP + steps and len(env.outcomes) == 0
    return before, after, env


def assert_bounded(before: dict, after: dict, steps: int, rss_budget: int) -> None:
    grown = after["rss"] - before["rss"]
    assert grown < rss_budget, f"RSS grew by {grown / 2**20:.1f} MiB over {steps} steps"
    assert after["objects"] - before["objects"] < 100, (before["objects"], after["objects"])
    # other tests of this process may hold outcomes and functions (session caches): compare counts
    assert after["outcomes"] - before["outcomes"] <= 0, "outcomes stay alive"  # the env's last one is replaced
    assert after["solvers"] == before["solvers"], "solvers were built after the warm-up cycle"
    assert after["functions"] <= before["functions"], "CasADi functions were created after the warm-up"


def test_memory_and_solvers_are_bounded_over_100_steps():
    before, after, env = measure(100)
    assert_bounded(before, after, 100, rss_budget=16 * 2**20)
    assert env.round == WARMUP + 100


@pytest.mark.slow
def test_memory_and_solvers_are_bounded_over_1000_steps():
    before, after, env = measure(1000, variant="P1")
    assert_bounded(before, after, 1000, rss_budget=24 * 2**20)
    assert env.round == WARMUP + 1000 and env.last_outcome.variant == "P1"


def test_the_probe_sees_a_leak():
    """Keeping a copy of every outcome (some 30 gc-tracked objects each) is caught by the census."""
    before, after, _ = measure(10, leak=True)
    assert after["objects"] - before["objects"] > 10 * 20
    assert after["outcomes"] - before["outcomes"] >= 10
    with pytest.raises(AssertionError):
        assert_bounded(before, after, 10, rss_budget=16 * 2**20)


def test_solvers_are_shared_across_environments_and_episodes():
    """A second environment of the same scenario, and new episodes, reuse the built solvers."""
    env = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, rounds=2, outcome_cache_size=0)
    for seed in (0, 1):
        env.reset(seed=seed)
        play(env, 2)
    size = len(default_cache())
    other = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, rounds=2, outcome_cache_size=0)
    other.reset(seed=5)
    play(other, 2)
    env.reset(seed=2)
    play(env, 2)
    assert len(default_cache()) == size
    # a cache of its own: the first pass over three report profiles builds one solver per shape it
    # needs (Stage 1 of N = 2 and of the leave-one-out N = 1, their corridor QPs, an IPOPT fallback
    # where PIQP stops); the second pass builds nothing
    cache = planners.MechanismCache()
    sizes = []
    for lam in ([1.0, 1.0], [100.0, 0.01], [0.02, 50.0]) * 2:
        planners.run(env.problem, lam, "P4", cache=cache)
        sizes.append(len(cache))
    assert sizes[2] >= 4 and sizes[2:] == [sizes[2]] * 4, sizes
    assert np.isfinite(env.last_outcome.social_valuation)
