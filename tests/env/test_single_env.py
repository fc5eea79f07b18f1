"""``aam_vcg_env/SingleReport-v1``: the single-agent Gymnasium wrapper (one learner, fixed opponents).

Every test runs the fast ``compact`` scenario.
"""

from __future__ import annotations

import re
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from gymnasium.utils.env_checker import data_equivalence

import aam_vcg_env
import planners
from aam_vcg_env import SingleReportEnv
from aam_vcg_env.infos import BASE_KEYS, NOT_RUN

COMPACT = {"scenario": "compact", "n_agents": 2}
#: the one warning class allowed: the documented unbounded (-inf, inf) observation Box
INFINITE_BOUNDS = re.compile(r"A Box observation space (minimum|maximum) value is -?infinity")


class ConstantPolicy:
    """A report policy that always plays ``action`` and remembers what it observed."""

    def __init__(self, action) -> None:
        self.action = action
        self.observations: list[np.ndarray] = []

    def act(self, observation):
        self.observations.append(np.array(observation))
        return self.action


def unexpected(caught) -> list[str]:
    return [f"{w.category.__name__}: {w.message}" for w in caught if not INFINITE_BOUNDS.search(str(w.message))]


def make(**kwargs) -> SingleReportEnv:
    return SingleReportEnv(**{**COMPACT, **kwargs})


@pytest.mark.parametrize("single_id", ["aam_vcg_env/SingleReport-v1", "aam_vcg_env/SingleReport-v0"])
def test_registered_in_gymnasium(single_id):
    """``SingleReport-v1`` and its documented alias ``SingleReport-v0`` make the same env."""
    assert aam_vcg_env.SINGLE_REPORT_ID == "aam_vcg_env/SingleReport-v1"
    assert aam_vcg_env.ID_ALIASES["aam_vcg_env/SingleReport-v0"] == aam_vcg_env.SINGLE_REPORT_ID
    assert single_id in gymnasium.registry
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Gymnasium notes that v0 is out of date: that is what an alias is
        env = gymnasium.make(single_id, **COMPACT, learner=1)
    assert isinstance(env.unwrapped, SingleReportEnv)
    assert env.unwrapped.learner == 1 and env.unwrapped.parallel.n_agents == 2
    _, info = env.reset(seed=0)
    assert set(info) == {*BASE_KEYS, "learner"} and info["status_code"] == NOT_RUN
    env.close()


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_gymnasium_env_checker(action_type):
    env = gymnasium.make("aam_vcg_env/SingleReport-v1", **COMPACT, action_type=action_type).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gymnasium_check_env(env)
    assert unexpected(caught) == []
    assert env.parallel.outcomes.hits + env.parallel.outcomes.misses > 0, "the checker must have stepped"


@pytest.mark.parametrize(("action_type", "report"), [("continuous", "scalar"), ("discrete", "per_term")])
def test_stable_baselines3_env_checker(action_type, report):
    env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = make(action_type=action_type, report=report)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env_checker.check_env(env, warn=True)
    assert unexpected(caught) == []
    assert env.parallel.outcomes.hits + env.parallel.outcomes.misses > 0


def test_spaces_are_the_learners_in_the_parallel_env():
    env = make(action_type="discrete", rounds=2)
    assert env.observation_space == env.parallel.observation_space("agent_0")
    assert env.action_space == env.parallel.action_space("agent_1")
    observation, info = env.reset(seed=0)
    assert env.observation_space.contains(observation)
    assert info["learner"] == 0 and info["round"] == 0


def test_episode_follows_the_parallel_env():
    env = make(learner=1, rounds=2)
    observation, _ = env.reset(seed=0)
    np.testing.assert_array_equal(observation, env.parallel.observe("agent_1"))
    observation, reward, terminated, truncated, info = env.step(env.codec.to_action(100.0))
    assert not terminated and not truncated
    assert info["learner"] == 1 and info["round"] == 1
    assert info["multiplier"] == 100.0
    assert reward == info["utility"] == float(env.parallel.last_outcome.utility[1])
    np.testing.assert_array_equal(env.parallel.last_outcome.multipliers, [[1.0, 1.0], [100.0, 100.0]])
    _, _, terminated, truncated, info = env.step(env.codec.to_action(1.0))
    assert terminated and not truncated and info["round"] == 2
    assert observation[-2] == info["cumulative_transfer"] - info["transfer"]
    assert set(info) == {*BASE_KEYS, "learner"} and info["status_code"] == planners.status_code("ok")
    assert env.run_info() == env.parallel.run_info() and env.run_info().status == "ok"


def test_random_learner_is_drawn_deterministically_per_seed():
    """learner='random' draws from the episode RNG: the same seed gives the same learner (reset only)."""
    first, second = make(learner="random", n_agents=3), make(learner="random", n_agents=3)
    drawn = []
    for seed in range(16):
        obs_a, info_a = first.reset(seed=seed)
        obs_b, info_b = second.reset(seed=seed)
        assert info_a["learner"] == info_b["learner"] == first.learner
        assert data_equivalence(obs_a, obs_b, exact=True)
        np.testing.assert_array_equal(obs_a, first.parallel.observe(f"agent_{first.learner}"))
        drawn.append(first.learner)
    assert set(drawn) == {0, 1, 2}, f"16 seeds should reach every agent, got {drawn}"
    again = [first.reset(seed=seed)[1]["learner"] for seed in range(16)]
    assert again == drawn


def test_fixed_learner_ignores_the_seed():
    env = make(learner=1, n_agents=3)
    assert {env.reset(seed=seed)[1]["learner"] for seed in range(5)} == {1}


@pytest.mark.parametrize("learner", [2, -1, True, "first", 1.0])
def test_bad_learner_is_a_validation_error(learner):
    with pytest.raises(planners.ValidationError) as excinfo:
        make(learner=learner)
    assert excinfo.value.field == "learner"


def test_opponent_policies_are_used():
    """An opponent that reports x100 changes the outcome's multipliers and the learner's utility."""
    truthful = make(learner=0)
    truthful.reset(seed=0)
    _, truthful_reward, _, _, _ = truthful.step(truthful.codec.to_action(1.0))
    np.testing.assert_array_equal(truthful.parallel.last_outcome.multipliers, [[1.0, 1.0], [1.0, 1.0]])

    policy = ConstantPolicy(truthful.codec.to_action(100.0))
    for opponents in (policy, {1: policy}):
        env = make(learner=0, opponents=opponents)
        env.reset(seed=0)
        _, reward, _, _, info = env.step(env.codec.to_action(1.0))
        np.testing.assert_array_equal(env.parallel.last_outcome.multipliers, [[1.0, 1.0], [100.0, 100.0]])
        assert info["multiplier"] == 1.0
        assert reward != truthful_reward
        # the policy saw its own agent's observation
        np.testing.assert_array_equal(policy.observations[-1], env.parallel.observe("agent_1"))
    assert len(policy.observations) == 2


def test_opponent_mapping_leaves_unlisted_agents_truthful():
    policy = ConstantPolicy(np.array([-1.0], dtype=np.float32))  # lambda = 0.01
    env = make(learner=1, n_agents=3, opponents={2: policy})
    env.reset(seed=0)
    env.step(env.codec.to_action(1.0))
    np.testing.assert_array_equal(env.parallel.last_outcome.multipliers[:, 0], [1.0, 1.0, 0.01])


def test_bad_opponent_action_names_the_opponent():
    env = make(learner=0, opponents=ConstantPolicy(np.array([3.0], dtype=np.float32)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="agent_1"):
        env.step(env.codec.to_action(1.0))


def test_ppo_runs_on_the_real_environment():
    """A tiny PPO run with discrete reports over compact(2) steps the real mechanism (the plumbing;
    what PPO learns is the slow test below)."""
    sb3 = pytest.importorskip("stable_baselines3")
    env = make(action_type="discrete", reward_mode="scaled")
    model = sb3.PPO("MlpPolicy", env, n_steps=8, batch_size=8, n_epochs=1, device="cpu", seed=0, verbose=0)
    model.learn(total_timesteps=16)
    assert model.num_timesteps == 16
    outcomes = env.parallel.outcomes
    assert outcomes.hits + outcomes.misses == 16, "one mechanism evaluation per env step (one-shot episodes)"
    assert len(outcomes) >= 1 and outcomes.misses >= 1
    # SB3's Monitor saw 16 one-step episodes with finite, order-one scaled utilities
    episodes = list(model.ep_info_buffer)
    assert len(episodes) == 16 and all(e["l"] == 1 for e in episodes)
    assert all(np.isfinite(e["r"]) and -100 < e["r"] < 0 for e in episodes)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)


#: PPO steps of the learning test: 512 one-shot episodes (the grid's 9 runs are cached, so this is
#: 9 mechanism runs plus PPO's updates); at 256 steps the measured policy already put 0.99 of its
#: mass on the side docs/rl.md states, with the seed below
PPO_STEPS = 512
#: the learning tests plan with the paper's sampled-only safety: they pin incentives, not safety, their
#: numbers were measured that way (docs/rl.md), and planning between the samples doubles every step's cost
SAMPLED_SAFETY = {"inter_sample_safety": False}


def learned_distribution(variant: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PPO as ``examples/ppo_probe.py`` trains it (agent 0 of compact(3) learns against truthful
    opponents, discrete grid, scaled rewards): the grid, the policy's probabilities and the exact
    utility of each grid point."""
    sb3 = pytest.importorskip("stable_baselines3")
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    env = SingleReportEnv(
        learner=0, scenario="compact", n_agents=3, variant=variant, action_type="discrete", reward_mode="scaled",
        mechanism_options=SAMPLED_SAFETY,
    )  # fmt: skip
    model = sb3.PPO(
        "MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=10, learning_rate=3e-3, seed=0, device="cpu", verbose=0
    )
    model.learn(total_timesteps=PPO_STEPS)
    observation, _ = env.reset(seed=0)
    obs_tensor, _ = model.policy.obs_to_tensor(observation)
    with torch.no_grad():
        probs = model.policy.get_distribution(obs_tensor).distribution.probs.numpy().ravel()
    grid = np.array(env.codec.grid)
    utilities = np.array([env.parallel.evaluate([lam, 1.0, 1.0]).utility[0] for lam in grid])
    return grid, probs, utilities


@pytest.mark.slow
def test_ppo_learns_to_overstate_under_p1_and_to_tell_the_truth_under_p4():
    """docs/rl.md's claim, measured: on compact(3), PPO learns ``lambda > 1`` under P1 (no transfers:
    overstating pays) and stays near 1 under P4 (the Clarke pivot makes truth the best report).
    Measured at 1,024 steps: probability 0.999 on ``lambda = 100`` under P1, 1.000 on 1 under P4."""
    grid, probs, utilities = learned_distribution("P1")
    assert grid[np.argmax(utilities)] > 1.0  # the exact best response overstates ...
    assert grid[np.argmax(probs)] > 1.0 and probs[grid > 1.0].sum() >= 0.9, probs  # ... and PPO learns it
    grid, probs, utilities = learned_distribution("P4")
    assert grid[np.argmax(utilities)] == 1.0  # truth is the exact best response ...
    near_one = (grid >= 10**-0.5 - 1e-9) & (grid <= 10**0.5 + 1e-9)
    assert grid[np.argmax(probs)] == 1.0 and probs[near_one].sum() >= 0.9, probs  # ... and PPO stays there


def test_grid_without_one_is_refused_clearly_when_opponents_default_to_truthful():
    """Truthful opponents need lambda = 1 on the discrete grid; without it the error says so."""
    with pytest.raises(ValueError, match="not on the grid"):
        make(action_type="discrete", multiplier_grid=(0.5, 2.0))


def test_grid_without_one_works_when_every_opponent_has_a_policy():
    policy = ConstantPolicy(1)  # lambda = 2.0
    env = make(action_type="discrete", multiplier_grid=(0.5, 2.0), opponents=policy)
    env.reset(seed=0)
    env.step(0)
    np.testing.assert_array_equal(env.parallel.last_outcome.multipliers[:, 0], [0.5, 2.0])
