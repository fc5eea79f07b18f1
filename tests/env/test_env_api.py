"""The PettingZoo environment (docs/design.md#public-surface, #determinism-and-errors): API conformance,
determinism, pickling, rendering, registration, bad actions, rewards, multi-round episodes and the Monte Carlo scenario.

Nearly everything runs the fast ``compact`` scenario (a mechanism run is a fraction of a second);
the paper's nominal case is stepped once, the Monte Carlo scenario once (about 3-4 s a step).

Over 350 lines: one test per clause of the environment's public contract (docs/design.md#public-surface); the
shared helpers (``make``, ``actions_for``) keep them in one module.
"""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test

import aam_vcg_env
import planners
from aam_vcg_env import scenarios
from aam_vcg_env.env import PUBLIC_SIZE, TYPE_SIZE, LandingParallelEnv
from aam_vcg_env.infos import BASE_KEYS, MISSING, NOT_RUN
from aam_vcg_env.outcome_cache import problem_fingerprint
from aam_vcg_env.rewards import utility_scale

COMPACT = {"scenario": "compact", "n_agents": 2}
INFO_KEYS = {"true_cost", "reported_cost", "pivot_cost", "transfer", "utility", "multiplier", "status_code", "safe"}
OK, FINAL_INFEASIBLE = planners.status_code("ok"), planners.status_code("final_infeasible")
#: compact(3) under P4 with the paper's unbounded mixing: the final re-solve is infeasible (a real failure)
FAILING = {
    "scenario": "compact",
    "n_agents": 3,
    "variant": "P4",
    "mechanism_options": {"bounded_mixing": False, "stage1_solver": "ipopt"},
}


def make(**overrides) -> LandingParallelEnv:
    return aam_vcg_env.parallel_env(**{**COMPACT, **overrides})


def actions_for(env: LandingParallelEnv, multipliers) -> dict:
    """The actions reporting ``multipliers`` (one per live agent, scalar or (lambda_Q, lambda_R))."""
    return {a: env.codec.to_action(m) for a, m in zip(env.agents, multipliers, strict=True)}


def assert_identical(a, b, what: str) -> None:
    assert data_equivalence(a, b, exact=True), f"{what} differ:\n{a}\n{b}"


class JitteredCompact:
    """A real scenario generator (no planner stand-in): compact(2) with per-agent cost scales drawn
    from the episode RNG at every round, so seeds and rounds matter but runs stay fast."""

    name = "compact-jitter"

    def __init__(self) -> None:
        self.base = scenarios.compact(2)

    def make_world(self) -> planners.Problem:
        return self.base

    def reset_world(self, world: planners.Problem, np_random: np.random.Generator) -> planners.Problem:
        scale = np_random.uniform(1.0, 3.0, size=world.n_agents)
        agents = tuple(
            dataclasses.replace(a, Q=s * a.Q, Qf=s * a.Qf, R=s * a.R) for a, s in zip(world.agents, scale, strict=True)
        )
        return dataclasses.replace(world, agents=agents, name=self.name)


# -- PettingZoo's own checks ---------------------------------------------------------------------------
API_GRID = [
    (action_type, report, rounds, "utility")
    for action_type in ("continuous", "discrete")
    for report in ("scalar", "per_term")
    for rounds in (1, 3)
] + [
    ("continuous", "scalar", 1, "scaled"),
    ("discrete", "scalar", 3, "scaled"),
    ("continuous", "per_term", 1, "gain"),
    ("discrete", "scalar", 1, "gain"),
]


@pytest.mark.parametrize(("action_type", "report", "rounds", "reward_mode"), API_GRID)
def test_parallel_api(action_type, report, rounds, reward_mode):
    """pettingzoo.test.parallel_api_test passes without warnings over the configuration grid."""
    env = make(action_type=action_type, report=report, rounds=rounds, reward_mode=reward_mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=rounds + 2)
    assert [str(w.message) for w in caught] == []
    # the episode really ran: every reset played `rounds` steps (the api test resets twice)
    assert env.round == rounds
    assert env.agents == []
    assert env.outcomes.hits + env.outcomes.misses >= 2 * rounds


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_parallel_seed_test(action_type):
    parallel_seed_test(lambda: make(action_type=action_type, rounds=2))


def test_aec_api_test():
    """The AEC version (parallel_to_aec) passes pettingzoo.test.api_test."""
    env = aam_vcg_env.env(**COMPACT, action_type="discrete")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(env, num_cycles=4)
    # the only warnings: the documented unbounded observation Box
    assert [str(w.message) for w in caught if "infinity" not in str(w.message)] == []


def test_spaces_and_observations_are_consistent():
    env = make(rounds=3)
    observations, infos = env.reset(seed=0)
    assert set(observations) == set(infos) == set(env.possible_agents) == {"agent_0", "agent_1"}
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert observations[agent].shape == (TYPE_SIZE + PUBLIC_SIZE * 2 + 2,)
        assert observations[agent].dtype == np.float64
        assert env.observation_space(agent).contains(observations[agent])
    # before the first step: the schema's keys, MISSING numbers and NOT_RUN (the strings are in run_info())
    assert set(infos["agent_0"]) == set(BASE_KEYS)
    assert infos["agent_0"]["status_code"] == NOT_RUN and infos["agent_0"]["round"] == 0
    assert env.run_info().scenario == "compact-2" and env.run_info().status == "not_run"


def test_observation_layout_matches_the_docstring():
    """Own type (Q, Qf, R), own public data, then the others' public data in index order."""
    env = make(n_agents=3)
    observations, _ = env.reset(seed=0)
    problem = scenarios.compact(3)

    def public(j):
        a = problem.agents[j]
        return [*a.x0, *a.goal, a.landing_step * problem.dynamics.dt]

    for i, agent in enumerate(env.possible_agents):
        a = problem.agents[i]
        expected = [*a.Q.ravel(), *a.Qf.ravel(), *a.R.ravel(), *public(i)]
        for j in range(3):
            if j != i:
                expected += public(j)
        np.testing.assert_array_equal(observations[agent], np.array(expected))
    state = env.state()
    assert state.shape == (3 * (TYPE_SIZE + PUBLIC_SIZE),)
    np.testing.assert_array_equal(state[: TYPE_SIZE + PUBLIC_SIZE], observations["agent_0"][: TYPE_SIZE + PUBLIC_SIZE])


# -- determinism ---------------------------------------------------------------------------------------
SEQUENCE = [(100.0, 0.01), (0.1, 3.0), (1.0, 1.0)]


def play(env: LandingParallelEnv, seed, sequence) -> list:
    """Reset with ``seed`` and play ``sequence`` of report profiles; every output of every call."""
    record = [env.reset(seed=seed)]
    for profile in sequence:
        record.append(env.step(actions_for(env, profile)))
    return record


def test_same_seed_same_actions_give_identical_episodes():
    """Two environments, same seed and actions: identical observations, rewards and infos every round."""
    first = play(aam_vcg_env.parallel_env(generator=JitteredCompact(), rounds=3), 7, SEQUENCE)
    second = play(aam_vcg_env.parallel_env(generator=JitteredCompact(), rounds=3), 7, SEQUENCE)
    assert len(first) == 4
    for k, (a, b) in enumerate(zip(first, second, strict=True)):
        assert_identical(a, b, f"call {k}")
    # the seed matters (the generator draws from the episode RNG), so the check above is not vacuous
    other = play(aam_vcg_env.parallel_env(generator=JitteredCompact(), rounds=3), 8, SEQUENCE[:1])
    assert not data_equivalence(first[0][0], other[0][0], exact=True)
    assert first[1][1] != other[1][1]


def test_reset_with_seed_after_other_episodes_reproduces_the_first():
    """No leakage between episodes: with the cache off, a replay recomputes every outcome bit for bit."""
    env = aam_vcg_env.parallel_env(generator=JitteredCompact(), rounds=2, outcome_cache_size=0)
    first = play(env, 3, SEQUENCE[:2])
    play(env, None, [(0.01, 100.0), (2.0, 0.5)])
    play(env, 11, [(30.0, 30.0), (1.0, 0.05)])
    misses = env.outcomes.misses
    replay = play(env, 3, SEQUENCE[:2])
    assert env.outcomes.misses == misses + 2, "the replay must recompute (cache disabled)"
    for k, (a, b) in enumerate(zip(first, replay, strict=True)):
        assert_identical(a, b, f"call {k}")


def test_outcome_cache_does_not_change_results():
    cached, uncached = make(rounds=2), make(rounds=2, outcome_cache_size=0)
    sequence = [(100.0, 0.01), (100.0, 0.01)]  # the second round revisits the first round's profile
    a, b = play(cached, 0, sequence), play(uncached, 0, sequence)
    assert cached.outcomes.hits == 1 and uncached.outcomes.hits == 0
    assert uncached.outcomes.misses == 2
    assert_identical(a[1:], b[1:], "steps")


CHILD = """
import aam_vcg_env
env = aam_vcg_env.parallel_env(scenario="compact", n_agents=2)
env.reset(seed=0)
_, rewards, _, _, infos = env.step({"agent_0": env.codec.to_action(100.0), "agent_1": env.codec.to_action(0.01)})
print(" ".join(float(rewards[a]).hex() + "," + float(infos[a]["transfer"]).hex() for a in ("agent_0", "agent_1")))
"""


def test_deterministic_across_processes():
    """Bit for bit across processes (a fresh interpreter gives the same numbers;
    docs/design.md#determinism-and-errors)."""
    env = make()
    env.reset(seed=0)
    _, rewards, _, _, infos = env.step(actions_for(env, (100.0, 0.01)))
    here = " ".join(float(rewards[a]).hex() + "," + float(infos[a]["transfer"]).hex() for a in ("agent_0", "agent_1"))
    root = Path(aam_vcg_env.__file__).resolve().parents[1]
    child = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, cwd=root, timeout=300, check=True
    )
    assert child.stdout.strip().splitlines()[-1] == here


# -- pickling ------------------------------------------------------------------------------------------
def test_pickled_env_continues_identically():
    env = make(rounds=3, action_type="discrete")
    env.reset(seed=5)
    env.step({"agent_0": 8, "agent_1": 4})
    copy = pickle.loads(pickle.dumps(env))
    assert copy is not env and copy.round == env.round == 1
    for profile in ({"agent_0": 0, "agent_1": 2}, {"agent_0": 6, "agent_1": 6}):
        assert_identical(env.step(profile), copy.step(profile), "steps after unpickling")
    assert env.agents == copy.agents == []
    assert_identical(env.state(), copy.state(), "states")
    # a copy of a continued env also resets and replays like the original
    assert_identical(env.reset(seed=9), copy.reset(seed=9), "resets")


def test_pickling_after_rgb_render_drops_the_viewer():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(actions_for(env, (1.0, 1.0)))
    frame = env.render()
    copy = pickle.loads(pickle.dumps(env))
    assert env._viewer is not None and copy._viewer is None
    np.testing.assert_array_equal(copy.render(), frame)


# -- rendering and registration --------------------------------------------------------------------------
def test_render_test_on_the_aec_env():
    """render_test calls its argument with render_mode=... for every mode in metadata."""
    seen = []

    def env_fn(render_mode=None):
        seen.append(render_mode)
        return aam_vcg_env.env(**COMPACT, action_type="discrete", render_mode=render_mode)

    render_test(env_fn, custom_tests={"ansi": lambda text: len(text) > 0})
    assert seen == ["human", "rgb_array", "human", "ansi"]


def test_render_modes_return_what_they_promise(capsys):
    rgb = make(render_mode="rgb_array")
    rgb.reset(seed=0)
    before = rgb.render()
    assert isinstance(before, np.ndarray) and before.dtype == np.uint8
    assert before.ndim == 3 and before.shape[2] == 3 and before.shape == (480, 640, 3)
    rgb.step(actions_for(rgb, (1.0, 1.0)))
    after = rgb.render()
    assert after.shape == before.shape and after.dtype == np.uint8
    assert np.any(after != before), "the frame must show the allocation after a step"
    rgb.close()

    ansi = make(render_mode="ansi")
    ansi.reset(seed=0)
    text = ansi.render()
    assert isinstance(text, str) and "no allocation yet" in text
    ansi.step(actions_for(ansi, (1.0, 1.0)))
    table = ansi.render()
    assert isinstance(table, str) and "no allocation yet" not in table and len(table.splitlines()) >= 3

    human = make(render_mode="human")
    human.reset(seed=0)
    capsys.readouterr()
    assert human.render() is None
    assert "compact-2" in capsys.readouterr().out

    assert make().render() is None  # render_mode None


@pytest.mark.parametrize("landing_id", ["aam_vcg_env/Landing-v1", "aam_vcg_env/Landing-v0"])
def test_registries_have_the_landing_env(landing_id):
    """``Landing-v1`` (the numeric info schema) and its documented alias ``Landing-v0``: the same env."""
    assert aam_vcg_env.LANDING_ID == "aam_vcg_env/Landing-v1"
    assert aam_vcg_env.ID_ALIASES["aam_vcg_env/Landing-v0"] == aam_vcg_env.LANDING_ID
    assert landing_id in pettingzoo.parallel_registry
    assert landing_id in pettingzoo.aec_registry
    par = pettingzoo.make("parallel", landing_id, **COMPACT, rounds=2)
    assert isinstance(par, LandingParallelEnv) and par.rounds == 2 and par.n_agents == 2
    assert par.metadata["name"] == "aam_vcg_landing_v1"
    _, infos = par.reset(seed=0)
    assert set(infos["agent_0"]) == set(BASE_KEYS)
    aec = pettingzoo.make("aec", landing_id, **COMPACT)
    assert isinstance(aec, pettingzoo.AECEnv)
    assert isinstance(aec.unwrapped, LandingParallelEnv)
    aec.reset(seed=0)
    assert aec.agent_selection == "agent_0"


def test_reimporting_does_not_reregister():
    """Registration is idempotent (PettingZoo warns when an id is overridden)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        aam_vcg_env._register()


# -- bad actions -----------------------------------------------------------------------------------------
BAD_ACTIONS = [
    ({}, np.array([np.nan], dtype=np.float32), "NaN"),
    ({}, np.array([np.inf], dtype=np.float32), "inf"),
    ({}, np.array([-np.inf], dtype=np.float32), "inf"),
    ({}, np.array([0.1, 0.2], dtype=np.float32), "shape"),
    ({}, np.zeros((1, 1), dtype=np.float32), "shape"),
    ({}, np.array([1.5], dtype=np.float32), "outside"),
    ({}, np.array([-1.01], dtype=np.float32), "outside"),
    ({"report": "per_term"}, np.array([0.0], dtype=np.float32), "shape"),
    ({"report": "per_term"}, np.array([0.0, np.nan], dtype=np.float32), "NaN"),
    ({"action_type": "discrete"}, 9, "outside"),
    ({"action_type": "discrete"}, -1, "outside"),
    ({"action_type": "discrete"}, 2.5, "integer"),
    ({"action_type": "discrete"}, float("nan"), "integer"),
    ({"action_type": "discrete"}, [1, 2], "integer"),
    ({"action_type": "discrete", "report": "per_term"}, np.array([1, 9]), "outside"),
    ({"action_type": "discrete", "report": "per_term"}, 3, "integer"),
]


@pytest.mark.parametrize(("config", "bad", "reason"), BAD_ACTIONS)
def test_bad_action_is_a_clear_error_naming_the_agent(config, bad, reason):
    env = make(**config)
    env.reset(seed=0)
    good = env.codec.to_action(1.0)
    with pytest.raises(ValueError, match="agent_1") as excinfo:
        env.step({"agent_0": good, "agent_1": bad})
    assert reason in str(excinfo.value)
    # the rejected step changed nothing and ran no mechanism
    assert env.round == 0 and env.agents == env.possible_agents
    assert env.outcomes.misses == env.outcomes.hits == 0


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_non_numeric_action_names_the_agent(action_type):
    env = make(action_type=action_type)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="agent_1"):
        env.step({"agent_0": env.codec.to_action(1.0), "agent_1": "high"})


def test_missing_and_unknown_agents_are_named():
    env = make()
    env.reset(seed=0)
    good = env.codec.to_action(1.0)
    with pytest.raises(ValueError, match="missing.*agent_1"):
        env.step({"agent_0": good})
    with pytest.raises(ValueError, match="unknown.*agent_7"):
        env.step({"agent_0": good, "agent_1": good, "agent_7": good})
    assert env.round == 0 and env.outcomes.misses == 0


def test_step_after_the_episode_ended_is_an_error():
    env = make()
    env.reset(seed=0)
    good = env.codec.to_action(1.0)
    env.step({"agent_0": good, "agent_1": good})
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"agent_0": good, "agent_1": good})
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset()
    env.step({"agent_0": good, "agent_1": good})  # usable again after reset


def test_step_before_reset_is_an_error():
    env = make()
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"agent_0": env.codec.to_action(1.0), "agent_1": env.codec.to_action(1.0)})


# -- infos and rewards -----------------------------------------------------------------------------------
def test_infos_carry_the_outcome_per_agent():
    env = make()
    env.reset(seed=0)
    _, rewards, _, _, infos = env.step(actions_for(env, (100.0, 0.01)))
    outcome = env.last_outcome
    assert outcome.status == planners.Status.OK
    reported = np.array([infos[a]["reported_cost"] for a in env.possible_agents])
    for i, agent in enumerate(env.possible_agents):
        info = infos[agent]
        assert INFO_KEYS <= set(info) and set(info) == set(BASE_KEYS)
        assert "mechanism_seconds" not in info
        assert info["status_code"] == OK and info["safe"] is True
        assert info["multiplier"] == (100.0, 0.01)[i]
        for key in ("true_cost", "reported_cost", "pivot_cost", "transfer", "utility"):
            assert info[key] == float(getattr(outcome, key)[i])
        assert info["utility"] == pytest.approx(-info["true_cost"] - info["transfer"], rel=1e-12)
        others = reported.sum() - reported[i]
        assert info["transfer"] == pytest.approx(others - info["pivot_cost"], rel=1e-9, abs=1e-9)
        assert rewards[agent] == info["utility"] == info["reward"]
    # the misreport shows in the reported cost (lambda * J_i(true-type cost of the allocation))
    assert infos["agent_1"]["reported_cost"] < infos["agent_1"]["true_cost"]


def test_include_timings_adds_timings_only_when_asked():
    env = make(include_timings=True, action_type="discrete")
    _, reset_infos = env.reset(seed=0)
    assert all(info["mechanism_seconds"] == MISSING for info in reset_infos.values())
    _, _, _, _, infos = env.step({"agent_0": 4, "agent_1": 4})
    for info in infos.values():
        assert set(info) == {*BASE_KEYS, "mechanism_seconds"}
        assert isinstance(info["mechanism_seconds"], float) and info["mechanism_seconds"] > 0
        assert info["mechanism_seconds"] == env.last_outcome.timings["total_s"]
    assert env.last_outcome.multipliers.tolist() == [[1.0, 1.0], [1.0, 1.0]]


def test_per_term_report_reaches_the_mechanism():
    env = make(report="per_term")
    env.reset(seed=0)
    _, _, _, _, infos = env.step(actions_for(env, [(10.0, 0.1), (1.0, 1.0)]))
    assert infos["agent_0"]["multiplier"] == pytest.approx((10.0, 0.1), rel=1e-6)
    assert infos["agent_1"]["multiplier"].tolist() == [1.0, 1.0]
    assert infos["agent_0"]["multiplier"].shape == (2,) and infos["agent_0"]["multiplier"].dtype == np.float64
    np.testing.assert_allclose(env.last_outcome.multipliers, [[10.0, 0.1], [1.0, 1.0]], rtol=1e-6)


def reference_utility(multipliers) -> np.ndarray:
    """Utilities of compact(2) under P4, straight from planners.run (not through the environment)."""
    outcome = planners.run(scenarios.compact(2), np.asarray(multipliers, dtype=float), "P4")
    assert outcome.status == planners.Status.OK
    return outcome.utility


def test_scaled_reward_is_utility_over_scale():
    utility_env, scaled_env = make(), make(reward_mode="scaled")
    profile = (100.0, 0.01)
    for env in (utility_env, scaled_env):
        env.reset(seed=0)
    _, u, _, _, u_infos = utility_env.step(actions_for(utility_env, profile))
    _, r, _, _, r_infos = scaled_env.step(actions_for(scaled_env, profile))
    scale = utility_scale(scenarios.compact(2))
    assert np.all(scale >= 1.0)
    np.testing.assert_array_equal(scaled_env.scale, scale)
    for i, agent in enumerate(scaled_env.possible_agents):
        assert r_infos[agent]["utility"] == u[agent]  # infos keep the raw utility
        assert r[agent] == pytest.approx(u[agent] / scale[i], rel=1e-12)
        assert abs(r[agent]) < 100, "scaled rewards are of order one"


def test_gain_reward_is_zero_when_truthful():
    env = make(reward_mode="gain", rounds=2)
    env.reset(seed=0)
    _, rewards, _, _, infos = env.step(actions_for(env, (1.0, 1.0)))
    assert rewards == {"agent_0": 0.0, "agent_1": 0.0}
    assert all(info["status_code"] == OK and info["utility"] < 0 for info in infos.values())
    assert env.outcomes.misses == 1, "truthful agents need no counterfactual run"
    # one misreporter: only it has a gain; the truthful agent's gain is zero
    _, rewards, _, _, infos = env.step(actions_for(env, (100.0, 1.0)))
    truthful = reference_utility([1.0, 1.0])
    assert rewards["agent_0"] == pytest.approx(infos["agent_0"]["utility"] - truthful[0], rel=1e-9, abs=1e-6)
    assert rewards["agent_0"] != 0.0
    assert rewards["agent_1"] == 0.0


def test_gain_reward_holds_the_others_fixed():
    """r_i = u_i(lambda) - u_i(lambda with i truthful): the counterfactual keeps the others' reports."""
    profile = (100.0, 0.01)
    env = make(reward_mode="gain")
    env.reset(seed=0)
    _, rewards, _, _, infos = env.step(actions_for(env, profile))
    u = reference_utility(profile)
    u0_truthful = reference_utility([1.0, 0.01])[0]
    u1_truthful = reference_utility([100.0, 1.0])[1]
    assert [infos[a]["utility"] for a in env.possible_agents] == pytest.approx(u.tolist(), rel=1e-9)
    assert rewards["agent_0"] == pytest.approx(u[0] - u0_truthful, rel=1e-9, abs=1e-6)
    assert rewards["agent_1"] == pytest.approx(u[1] - u1_truthful, rel=1e-9, abs=1e-6)
    assert rewards["agent_0"] != rewards["agent_1"]


@pytest.mark.parametrize("reward_mode", ["utility", "scaled", "gain"])
def test_failed_mechanism_gives_failure_utility(reward_mode):
    """A real failure (compact(3), P4 with the paper's unbounded mixing: final re-solve infeasible)."""
    env = aam_vcg_env.parallel_env(**FAILING, reward_mode=reward_mode, failure_utility=-3.0, rounds=2)
    env.reset(seed=0)
    observations, rewards, terminations, _, infos = env.step(actions_for(env, (1.0, 1.0, 1.0)))
    assert env.last_outcome.status == planners.Status.FINAL_INFEASIBLE
    scale = utility_scale(scenarios.compact(3))
    expected = {"utility": -3.0 * scale, "scaled": np.full(3, -3.0), "gain": np.zeros(3)}[reward_mode]
    assert [rewards[a] for a in env.possible_agents] == pytest.approx(expected.tolist(), rel=1e-12)
    assert all(np.isfinite(r) for r in rewards.values())
    for agent, info in infos.items():
        assert info["status_code"] == FINAL_INFEASIBLE and info["safe"] is False
        assert info["utility"] == info["transfer"] == MISSING  # NaN never leaks into infos
        assert np.isnan(env.last_outcome.utility).all()  # the outcome keeps its NaN
        assert info["reward"] == rewards[agent]
        assert info["cumulative_transfer"] == 0.0  # a failed round charges nothing
        assert observations[agent][-2] == 0.0
    assert not any(terminations.values())


def test_failure_utility_applies_to_a_misreport_under_gain():
    """Under gain a failing misreport is compared with the (also failing) truthful counterfactual."""
    env = aam_vcg_env.parallel_env(**FAILING, reward_mode="gain")
    env.reset(seed=0)
    _, rewards, _, _, _ = env.step(actions_for(env, (100.0, 1.0, 1.0)))
    assert env.last_outcome.status == planners.Status.FINAL_INFEASIBLE
    assert rewards == {"agent_0": 0.0, "agent_1": 0.0, "agent_2": 0.0}
    assert env.outcomes.misses == 2  # the profile and agent_0's truthful counterfactual


# -- several rounds ----------------------------------------------------------------------------------------
def test_multi_round_episode():
    env = make(rounds=3)
    observations, _ = env.reset(seed=0)
    for agent in env.possible_agents:
        assert observations[agent][-2:].tolist() == [0.0, 0.0]
    totals = dict.fromkeys(env.possible_agents, 0.0)
    for k, profile in enumerate(SEQUENCE, start=1):
        assert env.agents == env.possible_agents
        observations, rewards, terminations, truncations, infos = env.step(actions_for(env, profile))
        last = k == 3
        assert terminations == dict.fromkeys(env.possible_agents, last)
        assert truncations == dict.fromkeys(env.possible_agents, False)
        assert env.agents == ([] if last else env.possible_agents)
        for agent in env.possible_agents:
            totals[agent] += infos[agent]["transfer"]
            assert infos[agent]["round"] == k
            assert infos[agent]["cumulative_transfer"] == totals[agent]
            assert observations[agent][-2] == totals[agent]
            assert observations[agent][-1] == k / 3
            assert rewards[agent] == infos[agent]["utility"]
    assert any(t != 0.0 for t in totals.values())
    state = env.state()
    assert state.shape == (2 * (TYPE_SIZE + PUBLIC_SIZE) + 3,)
    np.testing.assert_array_equal(state[-3:], [totals["agent_0"], totals["agent_1"], 1.0])
    # a new episode starts from zero again
    observations, _ = env.reset(seed=0)
    assert all(obs[-2:].tolist() == [0.0, 0.0] for obs in observations.values())


def test_one_round_observation_has_no_round_fields():
    env = make()
    observations, _ = env.reset(seed=0)
    assert observations["agent_0"].shape == (TYPE_SIZE + PUBLIC_SIZE * 2,)


def test_every_round_draws_a_new_scenario_from_the_episode_rng():
    env = aam_vcg_env.parallel_env(generator=JitteredCompact(), rounds=3)
    record = play(env, 21, SEQUENCE)
    rng = np.random.default_rng(21)  # gymnasium's seeding.np_random(seed) is default_rng(seed)
    generator = JitteredCompact()
    drawn = [generator.reset_world(generator.base, rng) for _ in range(3)]
    observations = [record[0][0]] + [r[0] for r in record[1:3]]
    for problem, obs in zip(drawn, observations, strict=True):
        np.testing.assert_array_equal(obs["agent_0"][:16], problem.agents[0].Q.ravel())
        np.testing.assert_array_equal(obs["agent_1"][:16], problem.agents[1].Q.ravel())
    assert drawn[0].agents[0].Q[0, 0] != drawn[1].agents[0].Q[0, 0]
    # the last round's outcome was computed in the last round's scenario
    assert problem_fingerprint(env.last_outcome.problem) == problem_fingerprint(drawn[2])


# -- the defaults and the paper's scenarios -----------------------------------------------------------------
def test_default_env_is_the_paper_nominal_case_under_p4():
    """The documented defaults drive the env: paper-nominal, P4, utility reward, safety planned and
    checked between the samples too (one nominal step)."""
    env = aam_vcg_env.parallel_env()
    observations, _ = env.reset(seed=0)
    assert env.possible_agents == ["agent_0", "agent_1", "agent_2"]
    assert observations["agent_0"].shape == (TYPE_SIZE + 3 * PUBLIC_SIZE,)
    assert problem_fingerprint(env.problem) == problem_fingerprint(scenarios.get("paper-nominal"))
    actions = actions_for(env, scenarios.nominal_multipliers())
    _, rewards, terminations, _, infos = env.step(actions)
    outcome = env.last_outcome
    assert outcome.variant == "P4" and outcome.status == planners.Status.OK
    assert outcome.safety.continuous and all(infos[a]["safe"] is True for a in env.possible_agents)
    assert outcome.multipliers[:, 0] == pytest.approx([1.0, 1.0, 100.0], rel=1e-6)
    assert all(terminations.values())
    assert [rewards[a] for a in env.possible_agents] == outcome.utility.tolist()
    assert [infos[a]["transfer"] for a in env.possible_agents] == outcome.transfer.tolist()


def test_montecarlo_redraws_per_reset_seed():
    """Reset only (no solve): the draw is scenarios.sample(default_rng(seed)) and repeats with the seed."""
    env = aam_vcg_env.parallel_env(scenario="paper-montecarlo", n_agents=2)
    twin = aam_vcg_env.parallel_env(scenario="paper-montecarlo", n_agents=2)
    firsts = {}
    for seed in (0, 1, 2):
        obs, _ = env.reset(seed=seed)
        assert_identical(obs, twin.reset(seed=seed)[0], f"seed {seed}")
        expected = scenarios.sample(np.random.default_rng(seed), n_agents=2)
        assert problem_fingerprint(env.problem) == problem_fingerprint(expected)
        assert env.problem.name == "paper-montecarlo"
        firsts[seed] = obs["agent_0"]
    assert not np.array_equal(firsts[0], firsts[1]) and not np.array_equal(firsts[1], firsts[2])
    # reset() without a seed continues the episode RNG: a new draw, the same in both envs
    env.reset(seed=0)
    twin.reset(seed=0)
    obs, _ = env.reset()
    assert not np.array_equal(obs["agent_0"], firsts[0])
    assert_identical(obs, twin.reset()[0], "unseeded reset after the same seed")
    # and the drawn scale is that scenario's
    np.testing.assert_array_equal(env.scale, utility_scale(env.problem))


def test_montecarlo_rounds_use_the_drawn_scenarios():
    """One Monte Carlo step (about 3-4 s): round 1 solves the first draw, round 2 observes the second."""
    env = aam_vcg_env.parallel_env(scenario="paper-montecarlo", n_agents=2, rounds=2)
    obs0, _ = env.reset(seed=4)
    observations, rewards, terminations, _, infos = env.step(actions_for(env, (1.0, 1.0)))
    rng = np.random.default_rng(4)
    first, second = scenarios.sample(rng, n_agents=2), scenarios.sample(rng, n_agents=2)
    assert problem_fingerprint(env.last_outcome.problem) == problem_fingerprint(first)
    assert problem_fingerprint(env.problem) == problem_fingerprint(second)
    np.testing.assert_array_equal(obs0["agent_0"][:16], first.agents[0].Q.ravel())
    np.testing.assert_array_equal(observations["agent_0"][:16], second.agents[0].Q.ravel())
    assert not any(terminations.values())
    assert infos["agent_0"]["status_code"] == OK and env.run_info().status == "ok"
    assert rewards["agent_0"] == infos["agent_0"]["utility"]
