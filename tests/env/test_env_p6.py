"""The environment under the strategyproof variant P6: PettingZoo's checks, and truth pays in the env."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import aam_vcg_env
import planners


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_parallel_api_under_p6(action_type):
    env = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, variant="P6", action_type=action_type)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=3)
    assert [str(w.message) for w in caught] == []


def test_no_report_gains_in_the_environment_under_p6():
    """``reward_mode="gain"`` is ``u_i(report) - u_i(truth)``, the others fixed: under P6 it is at most the
    QP tolerance for every report of the discrete grid, and every step is ok."""
    env = aam_vcg_env.parallel_env(
        scenario="compact", n_agents=3, variant="P6", action_type="discrete", reward_mode="gain"
    )
    env.reset(seed=0)
    grid = env.config["multiplier_grid"]
    truthful = grid.index(1.0)
    worst = -np.inf
    for agent in env.possible_agents:
        for k in range(len(grid)):
            env.reset(seed=0)
            actions = {a: truthful for a in env.possible_agents}
            actions[agent] = k
            _, rewards, _, _, infos = env.step(actions)
            assert infos[agent]["status_code"] == planners.status_code("ok")
            scale = abs(infos[agent]["utility"] - rewards[agent]) or 1.0  # |u_i(truth)|
            worst = max(worst, rewards[agent] / scale)
    assert worst <= 1e-6, worst
