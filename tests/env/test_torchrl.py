"""TorchRL takes the environment as it is: ``PettingZooWrapper`` of the parallel env (continuous, discrete,
per-term, several rounds) and of the AEC env passes TorchRL's own ``check_env_specs`` and rolls out 3 steps
in which the mechanism really runs (its numbers arrive in the rollout's infos).

Every test runs the fast ``compact`` scenario (a few mechanism runs each).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import aam_vcg_env
import planners
from aam_vcg_env.infos import BASE_KEYS, NOT_RUN

#: TorchRL names the PettingZoo version it was tested with; any other version gets this note, nothing else may warn
TESTED_VERSION_NOTE = "PettingZoo in TorchRL is tested using version"
#: the smallest use of the wrapper, exactly as a user writes it: with no other line it must give a working TorchRL env
SNIPPET = """
import aam_vcg_env
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
env = PettingZooWrapper(env=aam_vcg_env.parallel_env(scenario="compact", n_agents=2, variant="P4"))
"""
OK = planners.status_code("ok")
DOC = Path(__file__).resolve().parents[2] / "docs" / "environment.md"


def checked_rollout(make) -> tuple:
    """``make()``'s env passes ``check_env_specs`` and a 3-step rollout (resetting when an episode ends),
    with no warning but TorchRL's note on the PettingZoo version."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = make()
        check_env_specs(env)
        rollout = env.rollout(3, break_when_any_done=False)
    assert [str(w.message) for w in caught if TESTED_VERSION_NOTE not in str(w.message)] == []
    assert rollout.batch_size == torch.Size([3])
    return env, rollout


def info_keys(env, group: str) -> set[str]:
    return set(env.observation_spec[group, "info"].keys())


def assert_mechanism_numbers(rollout, group: str, steps: list[int]) -> None:
    """In the given steps of the rollout the group's infos hold an ok run's numbers: the reward is the utility."""
    info = rollout["next", group, "info"]
    for k in steps:
        assert torch.all(info["status_code"][k] == OK)
        assert torch.all(info["multiplier"][k] > 0)
        torch.testing.assert_close(info["utility"][k], rollout["next", group, "reward"][k].squeeze(-1))
        torch.testing.assert_close(info["utility"][k], -info["true_cost"][k] - info["transfer"][k])


def test_the_snippet_as_written():
    namespace: dict = {}
    env, rollout = checked_rollout(lambda: (exec(SNIPPET, namespace), namespace["env"])[1])
    assert env.group_map == {"agent": ["agent_0", "agent_1"]}
    assert info_keys(env, "agent") == set(BASE_KEYS)
    assert torch.all(rollout["agent", "info", "status_code"][0] == NOT_RUN)  # the reset before the first step
    assert rollout["next", "done"].all()  # one-shot: every step ends an episode and the rollout resets
    assert_mechanism_numbers(rollout, "agent", [0, 1, 2])
    action = rollout["agent", "action"]
    assert action.shape == (3, 2, 1) and action.dtype == torch.float32 and torch.all(action.abs() <= 1)


def test_discrete_actions():
    env, rollout = checked_rollout(
        lambda: PettingZooWrapper(env=aam_vcg_env.parallel_env(scenario="compact", n_agents=2, action_type="discrete"))
    )
    grid = aam_vcg_env.default_config()["multiplier_grid"]
    action = rollout["agent", "action"]
    assert action.shape == (3, 2) and not action.dtype.is_floating_point
    multiplier = rollout["next", "agent", "info", "multiplier"].numpy().astype(np.float64)
    np.testing.assert_allclose(multiplier, np.array(grid)[action.numpy()], rtol=1e-6)
    assert_mechanism_numbers(rollout, "agent", [0, 1, 2])


def test_per_term_reports():
    parallel = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, report="per_term")
    env, rollout = checked_rollout(lambda: PettingZooWrapper(env=parallel))
    assert env.observation_spec["agent", "info", "multiplier"].shape == (2, 2)
    assert rollout["agent", "action"].shape == (3, 2, 2)
    last = parallel.last_outcome  # the third step's run, both terms of each report
    torch.testing.assert_close(
        rollout["next", "agent", "info", "multiplier"][2], torch.as_tensor(last.multipliers, dtype=torch.float32)
    )
    assert_mechanism_numbers(rollout, "agent", [0, 1, 2])


def test_several_rounds():
    env, rollout = checked_rollout(
        lambda: PettingZooWrapper(env=aam_vcg_env.parallel_env(scenario="compact", n_agents=2, rounds=3))
    )
    assert env.observation_spec["agent", "observation"].shape == (2, 36 + 9 * 2 + 2)
    assert rollout["next", "done"].squeeze(-1).tolist() == [False, False, True]  # one episode of three rounds
    assert rollout["next", "agent", "info", "round"][:, 0].tolist() == [1.0, 2.0, 3.0]
    transfers = rollout["next", "agent", "info", "transfer"]
    torch.testing.assert_close(rollout["next", "agent", "info", "cumulative_transfer"][2], transfers.sum(0))
    assert_mechanism_numbers(rollout, "agent", [0, 1, 2])


def test_the_aec_env():
    """TorchRL asks ``use_mask=True`` of every AEC env; one group per agent, one agent acts per step."""
    aec = aam_vcg_env.env(scenario="compact", n_agents=2)
    env, rollout = checked_rollout(lambda: PettingZooWrapper(env=aec, use_mask=True))
    assert env.group_map == {"agent_0": ["agent_0"], "agent_1": ["agent_1"]}
    assert info_keys(env, "agent_0") == info_keys(env, "agent_1") == set(BASE_KEYS)
    # step 1: agent_0 reports (no run yet); step 2: agent_1 reports and the mechanism runs; step 3 starts anew
    assert rollout["agent_0", "mask"].squeeze(-1).tolist() == [True, False, True]
    assert rollout["next", "agent_0", "info", "status_code"].squeeze(-1).tolist() == [NOT_RUN, OK, NOT_RUN]
    assert rollout["next", "done"].squeeze(-1).tolist() == [False, True, False]
    assert aec.unwrapped.last_outcome is None  # the third step's reset began a new episode
    reward = rollout["next", "agent_1", "reward"][1].squeeze()
    assert reward == pytest.approx(rollout["next", "agent_1", "info", "utility"][1].item(), rel=1e-6)
    assert reward < 0


def test_the_doc_example_runs(capsys):
    """docs/environment.md's "Using it from TorchRL" example runs as written and prints."""
    section = DOC.read_text().split("## Using it from TorchRL", 1)[1]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=TESTED_VERSION_NOTE)
        for k, block in enumerate(blocks):
            exec(compile(block, f"docs/environment.md TorchRL block {k}", "exec"), {})
    assert capsys.readouterr().out.strip()
