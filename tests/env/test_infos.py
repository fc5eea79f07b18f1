"""The info schema: one fixed set of numeric keys at reset and at every step, for every agent, in the
parallel env, the AEC env and the single-agent wrapper; the status table; the run's strings; the doc table.

Every test runs the fast ``compact`` scenario.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import parallel_seed_test

import aam_vcg_env
import planners
from aam_vcg_env.infos import BASE_KEYS, INFO_SCHEMA, MISSING, NOT_RUN, RunInfo, status_name

COMPACT = {"scenario": "compact", "n_agents": 2}
DOC = Path(__file__).resolve().parents[2] / "docs" / "environment.md"
#: compact(3) under P4 with the paper's unbounded mixing: the final re-solve is infeasible (a real failure)
FAILING = {
    "scenario": "compact",
    "n_agents": 3,
    "mechanism_options": {"bounded_mixing": False, "stage1_solver": "ipopt"},
}


def shape_of(value) -> tuple:
    """The value's kind and shape; fails on anything that is not a number or a float array."""
    if isinstance(value, np.ndarray):
        assert value.dtype == np.float64, value
        return ("array", value.shape)
    assert type(value) in (float, int, bool), f"{value!r} is not a number"
    return (type(value).__name__, ())


def assert_numeric(info: dict) -> None:
    for key, value in info.items():
        shape_of(value)
        assert not np.any(np.isnan(value)), f"{key} is NaN"


# -- the status table ----------------------------------------------------------------------------------------
def test_status_codes_name_every_status_once():
    assert sorted(planners.STATUS_CODES) == list(range(len(planners.Status)))
    assert set(planners.STATUS_CODES.values()) == set(planners.Status)
    for code, status in planners.STATUS_CODES.items():
        assert planners.status_code(status) == planners.status_code(status.value) == code
        assert status_name(code) == status.value
    assert planners.STATUS_CODES[0] is planners.Status.OK and status_name(NOT_RUN) == "not_run"
    with pytest.raises(TypeError):
        planners.STATUS_CODES[7] = planners.Status.OK  # read-only: the numbers never change meaning
    with pytest.raises(ValueError, match="bogus"):
        planners.status_code("bogus")
    with pytest.raises(ValueError, match="unknown status code 99"):
        status_name(99)


# -- one schema, reset and step alike --------------------------------------------------------------------------
CONFIGS = [
    {},
    {"action_type": "discrete"},
    {"report": "per_term"},
    {"action_type": "discrete", "report": "per_term", "rounds": 3},
    {"include_timings": True, "reward_mode": "gain"},
    {"variant": "P1", "reward_mode": "scaled"},  # P1's outcome has a NaN pivot: the info has MISSING
]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()) or "default")
def test_every_info_has_the_same_numeric_keys_at_reset_and_at_every_step(config):
    env = aam_vcg_env.parallel_env(**COMPACT, **config)
    keys = set(BASE_KEYS) | ({"mechanism_seconds"} if config.get("include_timings") else set())
    _, infos = env.reset(seed=0)
    shapes = {key: shape_of(value) for key, value in infos["agent_0"].items()}
    rng = np.random.default_rng(0)
    calls = [infos]
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        if rng.random() < 0.5:
            actions["agent_0"] = env.codec.to_action(100.0 if env.codec.action_type == "continuous" else 1.0)
        calls.append(env.step(actions)[4])
    assert len(calls) == 1 + env.rounds
    for k, infos in enumerate(calls):
        assert set(infos) == set(env.possible_agents)
        for agent, info in infos.items():
            assert set(info) == keys, (k, agent)
            assert_numeric(info)
            assert {key: shape_of(value) for key, value in info.items()} == shapes, (k, agent)
    # before the first step: the documented values
    first = calls[0]["agent_0"]
    assert first["status_code"] == NOT_RUN and first["safe"] is False and first["central_calls"] == 0
    assert first["round"] == 0 and first["cumulative_transfer"] == 0.0
    assert np.all(first["multiplier"] == MISSING) and first["utility"] == first["reward"] == MISSING
    # after it: the outcome's numbers (0.0 where the outcome has NaN)
    last, outcome = calls[-1]["agent_1"], env.last_outcome
    assert last["status_code"] == planners.status_code(outcome.status) == 0 and last["safe"] is True
    assert last["utility"] == outcome.utility[1] and last["central_calls"] == outcome.central_calls
    assert last["pivot_cost"] == (MISSING if config.get("variant") == "P1" else outcome.pivot_cost[1])
    assert last["multiplier"] == pytest.approx(outcome.multipliers[1, : env.codec.n_terms].squeeze())


def test_a_failed_run_has_the_schema_with_no_nan():
    env = aam_vcg_env.parallel_env(**FAILING)
    env.reset(seed=0)
    *_, infos = env.step({a: env.codec.to_action(1.0) for a in env.agents})
    assert env.last_outcome.status is planners.Status.FINAL_INFEASIBLE
    assert np.isnan(env.last_outcome.utility).all()
    for info in infos.values():
        assert set(info) == set(BASE_KEYS)
        assert_numeric(info)
        assert info["status_code"] == planners.status_code("final_infeasible")
        assert info["utility"] == info["true_cost"] == info["transfer"] == MISSING and info["safe"] is False
    run = env.run_info()
    assert run == RunInfo("compact-3", "P4", 1, "final_infeasible", 3, env.last_outcome.message)
    assert "final" in run.message


def test_parallel_seed_test_under_p1():
    """PettingZoo's seed test compares infos with ==: it passes under P1, whose outcomes have a NaN pivot."""
    parallel_seed_test(lambda: aam_vcg_env.parallel_env(**COMPACT, variant="P1", rounds=2))


def test_the_aec_env_has_the_same_schema():
    aec = aam_vcg_env.env(**COMPACT, action_type="discrete", rounds=2)
    aec.reset(seed=0)
    seen = [dict(aec.infos)]
    for _agent in aec.agent_iter():
        *_, terminated, truncated, _ = aec.last()
        aec.step(None if terminated or truncated else 8)
        seen.append(dict(aec.infos))
    assert aec.unwrapped.last_outcome is not None and aec.unwrapped.round == 2
    for infos in seen:
        for info in infos.values():
            assert set(info) == set(BASE_KEYS)
            assert_numeric(info)
    last = [infos for infos in seen if "agent_0" in infos][-1]  # dead agents leave the AEC infos at the end
    assert last["agent_0"]["multiplier"] == 100.0 and last["agent_0"]["round"] == 2
    assert aec.unwrapped.run_info().status == "ok"


def test_run_info_has_the_strings_the_infos_leave_out():
    env = aam_vcg_env.parallel_env(**COMPACT, rounds=2)
    env.reset(seed=0)
    assert env.run_info() == RunInfo("compact-2", "P4", 0, "not_run", NOT_RUN, "")
    env.step({a: env.codec.to_action(1.0) for a in env.agents})
    run = env.run_info()
    assert (run.scenario, run.round, run.status, run.status_code) == ("compact-2", 1, "ok", 0)
    assert run.message == env.last_outcome.message
    env.reset(seed=1)
    assert env.run_info().status == "not_run"


def test_single_report_env_infos_follow_the_schema():
    env = aam_vcg_env.SingleReportEnv(**COMPACT, learner=1, report="per_term")
    _, first = env.reset(seed=0)
    *_, last = env.step(env.codec.to_action((10.0, 0.1)))
    for info in (first, last):
        assert set(info) == {*BASE_KEYS, "learner"} and info["learner"] == 1
        assert_numeric(info)
        assert info["multiplier"].shape == (2,)
    assert first["status_code"] == NOT_RUN and last["status_code"] == 0
    assert env.run_info().status == "ok"


def test_the_v0_ids_are_aliases_of_v1():
    import pettingzoo

    for old, new in aam_vcg_env.ID_ALIASES.items():
        assert new.endswith("-v1") and old == new[:-1] + "0"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        old = pettingzoo.make("parallel", "aam_vcg_env/Landing-v0", **COMPACT)
    assert type(old) is type(aam_vcg_env.parallel_env(**COMPACT))
    assert set(old.reset(seed=0)[1]["agent_0"]) == set(BASE_KEYS)


# -- the doc ----------------------------------------------------------------------------------------------------
def test_the_doc_table_is_the_schema():
    """docs/environment.md's info table lists every key of INFO_SCHEMA in order, with its type and value before
    the first step."""
    section = DOC.read_text().split("**Infos**", 1)[1].split("\n\n", 2)
    rows = [line for line in "\n".join(section[:2]).splitlines() if line.startswith("| `")]
    parsed = [[cell.strip() for cell in row.strip("|").split("|")] for row in rows]
    assert [re.sub(r"`", "", cells[0]) for cells in parsed] == [f.key for f in INFO_SCHEMA]
    for cells, field in zip(parsed, INFO_SCHEMA, strict=True):
        assert cells[1] == field.type and cells[2] == field.meaning and cells[3] == field.before, field.key
