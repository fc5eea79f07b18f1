"""Every agent learns at once (:mod:`agents.marl`): SuperSuit conversion, SB3 vector-env checks, PPO end to end.

Every test runs the fast ``compact`` scenario; the slow test (``-m slow``) checks where the learned
multipliers go under P1 (above 1) and P4 (near 1), with the band measured beforehand (docs/rl.md,
"Every agent learns at once").
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

import aam_vcg_env
import planners
from aam_vcg_env.studies.exploitability import resolve_profile
from agents.marl import PPO_DEFAULTS, AgentSlots, learned_multipliers, make_vec_env, train

COMPACT = {"scenario": "compact", "n_agents": 2, "variant": "P1"}
OBS_SIZE = 36 + 9 * 2
#: the one warning class allowed: the documented unbounded (-inf, inf) observation Box
INFINITE_BOUNDS = re.compile(r"A Box observation space (minimum|maximum) value is -?infinity")


def unexpected(caught) -> list[str]:
    return [f"{w.category.__name__}: {w.message}" for w in caught if not INFINITE_BOUNDS.search(str(w.message))]


def observations(n_agents: int = 2, **config) -> tuple[list[np.ndarray], object]:
    env = aam_vcg_env.parallel_env(**{**COMPACT, "n_agents": n_agents, **config})
    obs, _ = env.reset(seed=0)
    return [obs[a] for a in env.possible_agents], env.codec


def test_supersuit_conversion_passes_sb3_vec_env_checks():
    from stable_baselines3.common.vec_env import VecCheckNan

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        venv = VecCheckNan(make_vec_env(copies=2, **COMPACT), raise_exception=True)
        obs = venv.reset()
        assert obs.shape == (4, OBS_SIZE) and venv.num_envs == 4  # 2 copies x 2 agents
        assert venv.action_space.shape == (1,) and venv.observation_space.shape == (OBS_SIZE,)
        for _ in range(2):
            actions = np.stack([venv.action_space.sample() for _ in range(4)])
            obs, rewards, dones, infos = venv.step(actions)
            assert obs.shape == (4, OBS_SIZE) and rewards.shape == (4,) and np.all(np.isfinite(rewards))
            assert dones.all()  # one-shot: every step ends the episode, SuperSuit resets
            # the last step's numbers, not the next reset's (SuperSuit merges those over them: ResetInfosAside)
            assert [info["status_code"] for info in infos] == [planners.status_code("ok")] * 4
            assert all(info["round"] == 1 and info["reset_info"]["status_code"] == -1 for info in infos)
            assert all("episode" in info for info in infos)  # VecMonitor's episode statistics
        venv.close()
    assert not unexpected(caught)


def test_observation_carries_the_agents_own_type():
    (o0, o1), _ = observations()
    problem = aam_vcg_env.scenarios.get("compact", n_agents=2)
    a = problem.agents[0]
    np.testing.assert_array_equal(o0[:36], np.concatenate([a.Q.ravel(), a.Qf.ravel(), a.R.ravel()]))
    assert not np.array_equal(o0, o1)  # same nominal weights, told apart by their own start, goal, landing


def test_all_agents_train_through_supersuit_and_sb3(tmp_path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        training = train(128, seed=3, **COMPACT)
    assert not unexpected(caught)
    (model,) = training.models
    assert model.num_timesteps == 128 and model.observation_space.shape == (OBS_SIZE,)
    curve = training.curve
    assert len(curve.steps) == 64 and curve.steps[-1] == 128  # 64 mechanism runs of 2 agents
    assert np.all(np.isfinite(np.array(curve.reward))) and np.array(curve.reward).shape == (64, 2)
    lam = np.array(curve.log_multiplier)
    assert lam.shape == (64, 2) and np.all(np.abs(lam) <= 2.0 + 1e-6) and np.ptp(lam) > 0  # explores
    obs, codec = observations()
    learned = learned_multipliers(training, obs, codec)
    assert learned.shape == (2,) and np.all((learned >= 0.01) & (learned <= 100))
    model.save(tmp_path / "model.zip")  # what `aam-vcg probe --profile MODEL` reads back
    problem = aam_vcg_env.scenarios.get("compact", n_agents=2)
    np.testing.assert_allclose(resolve_profile(str(tmp_path / "model.zip"), {0: problem})[0], learned, rtol=1e-6)


def test_independent_learners_step_together(tmp_path):
    training = train(64, independent=True, seed=1, ppo={"n_steps": 16, "batch_size": 16}, **COMPACT)
    assert len(training.models) == 2 and training.independent
    assert all(isinstance(m.get_env(), AgentSlots) and m.num_timesteps == 32 for m in training.models)
    assert np.array(training.curve.reward).shape == (32, 2) and np.all(np.isfinite(training.curve.reward))
    assert training.curve.steps[-1] == 64
    for i, model in enumerate(training.models):
        model.save(tmp_path / f"agent_{i}.zip")
    obs, codec = observations()
    problem = aam_vcg_env.scenarios.get("compact", n_agents=2)
    np.testing.assert_allclose(
        resolve_profile(str(tmp_path), {0: problem})[0], learned_multipliers(training, obs, codec), rtol=1e-6
    )


def test_worker_processes_step_the_same_rollouts():
    """SuperSuit's multiprocessing (``workers``) gives the numbers of the single-process env."""
    actions = np.linspace(-0.9, 0.9, 4, dtype=np.float32).reshape(4, 1)
    results = []
    for workers in (0, 2):
        venv = make_vec_env(copies=2, workers=workers, **COMPACT)
        venv.reset()
        obs, rewards, _, infos = venv.step(actions)
        results.append((obs, rewards, [info["multiplier"] for info in infos]))
        venv.close()
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
    assert results[0][2] == results[1][2]


@pytest.mark.slow
@pytest.mark.parametrize(("variant", "steps", "low", "high"), [("P1", 1500, 3.0, 100.0), ("P4", 1000, 0.3, 2.0)])
def test_learned_multipliers_move_under_p1_and_stay_near_one_under_p4(variant, steps, low, high):
    """compact-3, seed 0, shared policy: measured P1 7.08 for every agent after 1,500 agent steps and
    P4 0.529 after 1,000 (commit c16b06f; at e3d7a2e P1 8.58 and P4 0.549 after 1,500, P4 0.646 after
    3,000). Under P4 the learned report sits a little below 1: overstating costs more than
    understating there, so PPO's exploration noise tilts the mean down; the band is a factor 1/3 .. 2
    around the truth. P4 runs 1,000 steps (each step is four Stage 1s, P1's one): P1 after 1,000 steps
    is at 3.26, so a P4 under which overstating paid as under P1 would leave the band as well. P6 is
    not in this test: its utility is flat in the report over wide ranges (truth is weakly dominant),
    so PPO drifts there."""
    training = train(
        steps, seed=0, scenario="compact", n_agents=3, variant=variant, ppo=dict(PPO_DEFAULTS),
        mechanism_options={"inter_sample_safety": False},  # sampled-only, as measured: incentives, not safety
    )  # fmt: skip
    obs, codec = observations(3)
    learned = learned_multipliers(training, obs, codec)
    print(variant, "learned multipliers", learned)
    assert np.all((learned >= low) & (learned <= high)), learned


def test_marl_example_takes_the_mechanism_flags():
    """``examples/marl_ppo.py --sampled-safety`` (how docs/rl.md's MARL table is reproduced) reaches the env."""
    import importlib.util
    from pathlib import Path

    from aam_vcg_env.cli.mechanism_flags import mechanism_options

    path = Path(__file__).parents[2] / "examples" / "marl_ppo.py"
    spec = importlib.util.spec_from_file_location("marl_ppo_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert mechanism_options(module.parse_args(["--sampled-safety"])) == {"inter_sample_safety": False}
    assert mechanism_options(module.parse_args([])) == {}
