"""Determinism and isolation, beyond what ``test_env_api.py`` pins (one step across one
child process; two environments run one after the other; a cache-off replay; an in-process
pickle round trip):

- whole episodes (observations, rewards, infos) and ``planners.run`` outcomes across P2/P4/P5
  (with the default inter-sample safety) and the sampled-only option are bit-for-bit equal in
  child interpreters with different ``PYTHONHASHSEED`` values;
- two environments stepping *interleaved* in one process (sharing the process-wide solver cache,
  outcome caches off) give exactly what each gives alone in a fresh interpreter;
- no state leaks between problems of the same shape through the reused solvers, including the
  warm-started leave-one-out runs (``loo_guess="allocation"``), the inter-sample solvers (the
  default) and the sampled-only ones;
- an environment pickled mid-episode continues identically in another process.

Digests (``isolation_helpers.digest``) hash every float by its exact hex form.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import isolation_helpers as h
import numpy as np
import pytest

import planners
from aam_vcg_env import scenarios

HELPERS = Path(h.__file__).resolve()


def child(*args: str, hash_seed: str = "0"):
    """Run ``isolation_helpers.py`` in a fresh interpreter; its JSON answer."""
    env = {**os.environ, "PYTHONHASHSEED": hash_seed}
    done = subprocess.run(
        [sys.executable, str(HELPERS), *args],
        capture_output=True,
        text=True,
        cwd=HELPERS.parents[2],
        env=env,
        timeout=600,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_digest_sees_a_one_ulp_difference():
    """The comparisons below are bit for bit: the digest changes with the last bit of a float."""
    x = np.array([1.0, 2.0])
    y = x.copy()
    y[1] = np.nextafter(y[1], 3.0)
    assert h.digest(x) != h.digest(y)
    assert h.digest({"a": 0.1}) != h.digest({"a": np.nextafter(0.1, 1.0)})
    assert h.digest({"a": 0.1, "b": x}) == h.digest({"b": x.copy(), "a": 0.1})


def test_run_outcomes_identical_across_processes_and_hash_seeds():
    """(The interleaving test's child runs with yet another hash seed, test_env_api's with the default.)"""
    assert child("run", hash_seed="12345") == h.run_digest()


def test_interleaved_environments_equal_solo_runs_in_a_fresh_process():
    """A and B share this process's solver cache and step alternately; each must see exactly the
    numbers it sees alone (computed in a child interpreter, with nothing shared)."""
    a, b = h.env_a(), h.env_b()
    got_a, got_b = [h.digest(a.reset(seed=1))], [h.digest(b.reset(seed=2))]
    for profile_a, profile_b in zip(h.PROFILES_A, h.PROFILES_B, strict=True):
        got_a += h.step_digests(a, [profile_a])
        got_b += h.step_digests(b, [profile_b])
    assert a.outcomes.misses == 3 and b.outcomes.misses == 3 and len(a.outcomes) == len(b.outcomes) == 0
    solo = child("solo", hash_seed="99")
    assert got_a == solo["A"]
    assert got_b == solo["B"]
    assert len(set(got_a)) == len(got_a)  # every round differs (the digests are not vacuous)


def outcome_arrays(outcome: planners.Outcome) -> dict:
    return {
        "status": outcome.status.value,
        "states": outcome.states,
        "controls": outcome.controls,
        "true_cost": outcome.true_cost,
        "reported_cost": outcome.reported_cost,
        "pivot_cost": outcome.pivot_cost,
        "transfer": outcome.transfer,
        "mixing": outcome.allocation.mixing,
        "nominal": outcome.allocation.nominal.states,
        "continuous": [outcome.min_separation_continuous, outcome.min_obstacle_clearance_continuous],
    }


@pytest.mark.parametrize(
    ("variant", "options"),
    [
        ("P4", {}),
        ("P5", {}),
        ("P4", {"loo_guess": "allocation"}),
        ("P4", {"inter_sample_safety": False}),
        ("P4", {"stage1_solver": "ipopt"}),
    ],
)
def test_no_leakage_between_problems_of_the_same_shape(variant, options):
    """Run A, then B (same shape, other data, so the very same built solvers), then A again: the
    second A equals the first bit for bit, and equals A from a fresh solver cache."""
    generator = h.JitteredCompact(2)
    rng = np.random.default_rng(7)
    problem_a = generator.reset_world(generator.make_world(), rng)
    problem_b = generator.reset_world(generator.make_world(), rng)
    cache = planners.MechanismCache()
    first = planners.run(problem_a, [1.0, 100.0], variant, cache=cache, **options)
    other = planners.run(problem_b, [50.0, 0.02], variant, cache=cache, **options)
    size = len(cache)
    again = planners.run(problem_a, [1.0, 100.0], variant, cache=cache, **options)
    fresh = planners.run(problem_a, [1.0, 100.0], variant, cache=planners.MechanismCache(), **options)
    assert first.ok and other.ok
    assert len(cache) == size  # A again reused B's solvers: nothing was rebuilt
    assert h.digest(outcome_arrays(first)) != h.digest(outcome_arrays(other))
    assert h.digest(outcome_arrays(again)) == h.digest(outcome_arrays(first))
    assert h.digest(outcome_arrays(fresh)) == h.digest(outcome_arrays(first))


def test_no_leakage_between_episodes_with_warm_started_leave_one_out():
    """Episodes of one env (cache off) with the allocation-warm-started pivots: replaying the first
    episode after two others reproduces it."""
    import aam_vcg_env

    env = aam_vcg_env.parallel_env(
        generator=h.JitteredCompact(3),
        rounds=2,
        outcome_cache_size=0,
        mechanism_options={"loo_guess": "allocation"},
    )
    profiles = [(100.0, 1.0, 0.01), (1.0, 1.0, 1.0)]
    first = [h.digest(env.reset(seed=3))] + h.step_digests(env, profiles)
    env.reset(seed=4)
    h.step_digests(env, [(0.01, 0.01, 100.0), (5.0, 0.2, 1.0)])
    env.reset()
    h.step_digests(env, [(1.0, 100.0, 1.0), (1.0, 1.0, 1.0)])
    replay = [h.digest(env.reset(seed=3))] + h.step_digests(env, profiles)
    assert replay == first


def test_pickled_env_continues_identically_in_another_process(tmp_path):
    env = h.env_a()
    env.reset(seed=1)
    env.step(h.actions(env, h.PROFILES_A[0]))
    path = tmp_path / "env.pkl"
    path.write_bytes(pickle.dumps(env))
    here = h.step_digests(env, h.PROFILES_A[1:])
    assert child("continue", str(path), hash_seed="7") == here
    # and the continuation is what a never-pickled env does from the start
    assert here == h.solo("A")[2:]


def test_pickled_env_with_a_warm_outcome_cache_continues_identically():
    """The copy carries the outcome cache; hits on either side return the same numbers."""
    import aam_vcg_env

    env = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, rounds=4)
    env.reset(seed=0)
    env.step(h.actions(env, (100.0, 0.01)))
    copy = pickle.loads(pickle.dumps(env))
    assert len(copy.outcomes) == len(env.outcomes) == 1
    profiles = [(100.0, 0.01), (1.0, 1.0), (100.0, 0.01)]  # a cached profile, a new one, cached again
    assert h.step_digests(env, profiles) == h.step_digests(copy, profiles)
    assert copy.outcomes.hits == env.outcomes.hits == 2


def test_scenario_generator_draws_depend_on_the_seed_only():
    """Two generators, different call histories: the same seed gives the same problem."""
    generator = h.JitteredCompact(2)
    rng = np.random.default_rng(5)
    for _ in range(3):
        generator.reset_world(generator.make_world(), rng)
    a = generator.reset_world(generator.make_world(), np.random.default_rng(11))
    b = h.JitteredCompact(2).reset_world(scenarios.compact(2), np.random.default_rng(11))
    assert planners.problem_to_dict(a) == planners.problem_to_dict(b)
