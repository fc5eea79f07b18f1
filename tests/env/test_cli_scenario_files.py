"""Bad scenario files at the command line: ``aam-vcg run --scenario FILE`` ends with one readable line
and exit status 2, never a traceback, whatever the file holds (hypothesis: wrong types, NaN and
infinities, missing fields, huge numbers, deep nesting, in JSON and YAML); a horizon or agent count
beyond the memory cap (``planners.problem.MEMORY_LIMIT``) is refused with a field-named error before
anything of that size is allocated.
"""

from __future__ import annotations

import copy
import itertools
import json
import time

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planners
from aam_vcg_env import cli
from planners import scenarios
from planners.problem import MEMORY_LIMIT, memory_estimate

BASE = planners.problem_to_dict(scenarios.get("compact", n_agents=2))
_names = itertools.count()


class Accepted(Exception):
    """Raised in place of ``planners.run``: the file was a valid scenario (no solver runs in this test)."""


def _paths(value, prefix=()):
    """Every path into ``value`` (dict keys and list indices), the root included."""
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _paths(item, (*prefix, index))


PATHS = list(_paths(BASE))
huge = st.sampled_from([1e308, -1e308, 10**400, -(10**400), 2**63, 1e-320])
bad_values = st.one_of(
    st.text(max_size=5),
    st.booleans(),
    st.none(),
    st.sampled_from([float("nan"), float("inf"), float("-inf")]),
    huge,
    st.integers(-(10**6), 10**6),
    st.lists(st.floats(allow_nan=True), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@st.composite
def malformed(draw) -> dict | list | str:
    """The base scenario with a few fields replaced by bad values or deleted, or a whole bad document."""
    kind = draw(st.sampled_from(["replace", "delete", "replace", "document"]))
    if kind == "document":
        return draw(st.one_of(bad_values, st.just("deep")))
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS[1:]))
        target = data
        try:
            for key in path[:-1]:
                target = target[key]
            if kind == "delete":
                del target[path[-1]]
            else:
                target[path[-1]] = draw(bad_values)
        except (KeyError, IndexError, TypeError):  # an earlier change removed or replaced the path
            continue
    return data


def write(tmp_path, data, suffix: str):
    path = tmp_path / f"scenario-{next(_names)}{suffix}"
    if data == "deep":  # nesting far beyond any parser's recursion limit
        path.write_text("[" * 100_000 + "]" * 100_000 if suffix == ".json" else "- " * 20_000 + "1")
    elif suffix == ".json":
        path.write_text(json.dumps(data))  # NaN and Infinity as JSON's common extension tokens
    else:
        path.write_text(yaml.safe_dump(data))
    return path


def run_cli(path, capsys) -> tuple[int | None, str]:
    """``aam-vcg run --scenario path``: (exit status, stderr); None when the scenario was accepted."""
    capsys.readouterr()
    try:
        status = cli.main(["run", "--scenario", str(path), "--multipliers", "1,1"])
    except Accepted:
        status = None
    return status, capsys.readouterr().err


@pytest.fixture
def no_solver(monkeypatch):
    def accepted(*args, **kwargs):
        raise Accepted

    monkeypatch.setattr(planners, "run", accepted)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=malformed(), suffix=st.sampled_from([".json", ".yaml"]))
def test_a_malformed_scenario_file_is_one_line_and_exit_2(tmp_path, capsys, no_solver, data, suffix):
    path = write(tmp_path, data, suffix)
    status, err = run_cli(path, capsys)
    if status is None:  # the changes happened to leave a valid scenario: it loads as one
        assert isinstance(scenarios.load(path), planners.Problem)
    else:
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1, err
        assert lines[0].startswith("aam-vcg: error: ") and "Traceback" not in err


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_fixed_malformed_files(tmp_path, capsys, no_solver, suffix):
    """One file of each kind the property draws, so each is exercised whatever hypothesis picks."""
    cases = {
        "wrong type": {**BASE, "agents": "two"},
        "NaN": {**BASE, "dt": float("nan")},
        "missing": {k: v for k, v in BASE.items() if k != "agents"},
        "huge": {**BASE, "radius": 10**400},
        "deep": "deep",
        "not a mapping": [1, 2, 3],
        "agent not a mapping": {**BASE, "agents": [1, 2]},
        "obstacles not a list": {**BASE, "obstacles": {"center": [0, 0], "radius": 1}},
    }
    for name, data in cases.items():
        status, err = run_cli(write(tmp_path, data, suffix), capsys)
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1 and lines[0].startswith("aam-vcg: error: "), (name, err)


# -- the memory cap --------------------------------------------------------------------------------------------
def test_a_horizon_beyond_the_memory_cap_is_refused_naming_the_field(tmp_path, capsys, no_solver):
    assert memory_estimate(2, 10**9) > MEMORY_LIMIT > memory_estimate(2, 10**5)
    for field, data in {
        "horizon_steps": {**BASE, "horizon_steps": 10**9},
        "agents[0].landing_step": {**BASE, "agents": [{**BASE["agents"][0], "landing_step": 10**9}, BASE["agents"][1]]},
    }.items():
        started = time.perf_counter()
        with pytest.raises(planners.ValidationError) as info:
            planners.problem_from_dict(data)
        assert time.perf_counter() - started < 5.0  # refused before anything of that size exists
        assert info.value.field == field and "GiB" in info.value.reason and "cap" in info.value.reason
        status, err = run_cli(write(tmp_path, data, ".json"), capsys)
        assert status == 2 and f"aam-vcg: error: {field}: " in err


def test_an_agent_count_beyond_the_memory_cap_is_refused_naming_the_field():
    n = next(n for n in range(2, 1000) if memory_estimate(n, 1) > MEMORY_LIMIT)
    agents = [
        planners.AgentSpec([10.0, 1.0 * i, 0, 0], [0.0, 1.0 * i, 0, 0], 40, *[planners.scenarios.NOMINAL_Q] * 2,
                           planners.scenarios.NOMINAL_R)
        for i in range(n)
    ]  # fmt: skip
    with pytest.raises(planners.ValidationError) as info:
        planners.Problem(agents=agents)
    assert info.value.field == "agents" and f"{n} agents" in info.value.reason
    planners.Problem(agents=agents[:30])  # 30 agents at 40 steps fit
