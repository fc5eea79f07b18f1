"""Bad scenario files at the command line: ``aam-vcg run --scenario FILE`` ends with one readable line
and exit status 2, never a traceback, whatever the file holds (hypothesis: wrong types, NaN and
infinities, missing fields, huge and extreme finite numbers, misspelt keys, deep nesting, in JSON and
YAML); a horizon or agent count beyond the memory cap (``planners.problem.MEMORY_LIMIT``) is refused
with a field-named error before anything of that size is allocated.
"""

from __future__ import annotations

import copy
import itertools
import json
import subprocess
import sys
import time

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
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
#: the paths that end in a mapping's key (what a misspelling renames)
KEY_PATHS = [path for path in PATHS[1:] if isinstance(path[-1], str)]


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _at(data, path):
    for key in path:
        data = data[key]
    return data


#: the numeric fields of the base scenario (dt, radius, ..., agents[i].x0, agents[i].Q, obstacles[j].center)
NUMERIC_FIELDS = [
    path
    for path in KEY_PATHS
    if path not in {("agents",), ("obstacles",)}
    and any(_is_number(_at(BASE, p)) for p in PATHS if p[: len(path)] == path)
]
huge = st.sampled_from([1e308, -1e308, 10**400, -(10**400), 2**63, 1e-320])
#: extreme finite floats: near double precision's largest and smallest magnitudes, and beyond any range
extreme = st.one_of(
    st.sampled_from([sys.float_info.max, -sys.float_info.max, sys.float_info.min, 5e-324, -5e-324]),
    st.floats(min_value=1e6, max_value=sys.float_info.max),
    st.floats(max_value=-1e6, min_value=-sys.float_info.max),
    st.floats(min_value=-1e-300, max_value=1e-300),
)
bad_values = st.one_of(
    st.text(max_size=5),
    st.booleans(),
    st.none(),
    st.sampled_from([float("nan"), float("inf"), float("-inf")]),
    huge,
    extreme,
    st.integers(-(10**6), 10**6),
    st.lists(st.floats(allow_nan=True), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@st.composite
def misspelt(draw, key: str) -> str:
    """``key`` with one typo: a letter dropped, doubled, swapped with the next, replaced or its case changed."""
    i = draw(st.integers(0, len(key) - 1))
    typo = draw(st.sampled_from(["drop", "double", "swap", "replace", "case"]))
    if typo == "drop" and len(key) > 1:
        return key[:i] + key[i + 1 :]
    if typo == "swap" and i + 1 < len(key) and key[i] != key[i + 1]:
        return key[:i] + key[i + 1] + key[i] + key[i + 2 :]
    if typo == "replace":
        return key[:i] + draw(st.sampled_from([c for c in "abcdefghijklmnopqrstuvwxyz_" if c != key[i]])) + key[i + 1 :]
    if typo == "case" and key[i].swapcase() != key[i]:
        return key[:i] + key[i].swapcase() + key[i + 1 :]
    return key[: i + 1] + key[i] + key[i + 1 :]  # doubled


@st.composite
def misspelling(draw) -> tuple[dict, str]:
    """The base scenario with one key misspelt (never into another known key of its mapping), and
    the field the error must name."""
    path = draw(st.sampled_from(KEY_PATHS))
    siblings = set(_at(BASE, path[:-1]))  # the keys of the mapping the key is in
    wrong = draw(misspelt(path[-1]).filter(lambda k: k not in siblings))
    data = copy.deepcopy(BASE)
    target = _at(data, path[:-1])
    target[wrong] = target.pop(path[-1])
    where = "".join(f"[{key}]" if isinstance(key, int) else f".{key}" for key in path[:-1]).lstrip(".")
    return data, f"{where}.{wrong}" if where else wrong


@st.composite
def malformed(draw) -> dict | list | str:
    """The base scenario with a few fields replaced by bad values or deleted, or a whole bad document."""
    kind = draw(st.sampled_from(["replace", "delete", "replace", "document", "extreme"]))
    if kind == "document":
        return draw(st.one_of(bad_values, st.just("deep")))
    data = copy.deepcopy(BASE)
    if kind == "extreme":  # a field (each as likely as any other), then one of its numbers
        field = draw(st.sampled_from(NUMERIC_FIELDS))
        path = draw(st.sampled_from([p for p in PATHS if p[: len(field)] == field and _is_number(_at(BASE, p))]))
        _at(data, path[:-1])[path[-1]] = draw(extreme)
        return data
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


def _with(path, value) -> dict:
    data = copy.deepcopy(BASE)
    _at(data, path[:-1])[path[-1]] = value
    return data


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=malformed(), suffix=st.sampled_from([".json", ".yaml"]))
@example(data=_with(("agents", 0, "x0", 0), 1e308), suffix=".json")  # the start that overflowed the validation
@example(data=_with(("agents", 1, "Q", 0, 0), sys.float_info.max), suffix=".yaml")
@example(data={"\x1e": 0}, suffix=".json")  # a key that is a line break to str.splitlines
def test_a_malformed_scenario_file_is_one_line_and_exit_2(tmp_path, capsys, no_solver, data, suffix):
    path = write(tmp_path, data, suffix)
    status, err = run_cli(path, capsys)
    if status is None:  # the changes happened to leave a valid scenario: it loads as one
        assert isinstance(scenarios.load(path), planners.Problem)
    else:
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1, err
        assert lines[0].startswith("aam-vcg: error: ") and "Traceback" not in err


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=misspelling(), suffix=st.sampled_from([".json", ".yaml"]))
def test_a_misspelt_key_is_one_line_naming_it_and_exit_2(tmp_path, capsys, no_solver, case, suffix):
    """A misspelt key, required or optional, anywhere in the file: never read as a default, never
    accepted; the error names the key and the nearest known one (or lists the known keys)."""
    data, field = case
    status, err = run_cli(write(tmp_path, data, suffix), capsys)
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"aam-vcg: error: {field}: unknown key; "), (field, err)
    assert "did you mean '" in lines[0] or "expected one of " in lines[0]


@pytest.mark.parametrize(
    ("path", "wrong", "field", "nearest"),
    [
        ((), "vmax", "vmax", "v_max"),
        ((), "separation_margn", "separation_margn", "separation_margin"),
        ((), "horizon_stepz", "horizon_stepz", "horizon_steps"),
        (("agents", 1), "qf", "agents[1].qf", "Qf"),
        (("agents", 0), "landing", "agents[0].landing", "landing_step"),
        (("obstacles", 0), "centre", "obstacles[0].centre", "center"),
    ],
)
def test_misspelt_optional_and_required_keys_name_the_nearest_known_one(
    tmp_path, capsys, no_solver, path, wrong, field, nearest
):
    data = copy.deepcopy(BASE)
    target = _at(data, path)
    target[wrong] = target.get(nearest, 1.0)
    if path:  # a required key of an agent or obstacle: renamed, not added
        del target[nearest]
    status, err = run_cli(write(tmp_path, data, ".yaml"), capsys)
    assert status == 2 and err.strip() == f"aam-vcg: error: {field}: unknown key; did you mean {nearest!r}?"
    # an explicit option reads a file with extra keys of its own (the default rule refuses it)
    if not path:
        assert isinstance(scenarios.load(write(tmp_path, data, ".json"), allow_unknown_keys=True), planners.Problem)
        with pytest.raises(planners.ValidationError):
            scenarios.load(write(tmp_path, data, ".json"))


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("agents", 0, "x0", 0), 1e308, "agents[0].x0"),
        (("agents", 1, "goal", 1), -1e308, "agents[1].goal"),
        (("agents", 0, "x0", 2), 1e300, "agents[0].x0"),
        (("obstacles", 0, "center", 0), 1e200, "obstacles[0].center"),
        (("obstacles", 1, "radius"), 1e308, "obstacles[1].radius"),
        (("dt",), 1e308, "dt"),
        (("dt",), 5e-324, "dt"),
        (("v_max",), 1e308, "v_max"),
        (("u_max",), 1e308, "u_max"),
        (("radius",), 1e308, "radius"),
        (("separation_margin",), 1e308, "separation_margin"),
        (("agents", 0, "Q", 0, 0), sys.float_info.max, "agents[0].Q"),
        (("agents", 1, "R", 1, 1), sys.float_info.max, "agents[1].R"),
    ],
)
def test_an_extreme_number_is_one_line_naming_its_field_and_exit_2(tmp_path, capsys, no_solver, path, value, field):
    """``x0 = 1e308`` once overflowed in the validation's cost bound (a traceback, exit 1): every
    number has a range now, checked before any arithmetic."""
    data = copy.deepcopy(BASE)
    _at(data, path[:-1])[path[-1]] = value
    status, err = run_cli(write(tmp_path, data, ".json"), capsys)
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and lines[0].startswith(f"aam-vcg: error: {field}: "), err


def test_the_huge_start_of_the_report_is_refused_by_the_installed_command(tmp_path):
    """The exact command of the report, as a subprocess: one line on stderr, exit 2."""
    data = copy.deepcopy(BASE)
    data["agents"][0]["x0"][0] = 1e308
    path = write(tmp_path, data, ".json")
    out = subprocess.run(
        [sys.executable, "-m", "aam_vcg_env", "run", "--scenario", str(path), "--multipliers", "1,1"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert out.stderr.startswith("aam-vcg: error: agents[0].x0: position [1e+308") and "Traceback" not in out.stderr


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_fixed_malformed_files(tmp_path, capsys, no_solver, suffix):
    """One file of each kind the property draws, so each is exercised whatever hypothesis picks."""
    cases = {
        "wrong type": {**BASE, "agents": "two"},
        "NaN": {**BASE, "dt": float("nan")},
        "missing": {k: v for k, v in BASE.items() if k != "agents"},
        "huge": {**BASE, "radius": 10**400},
        "huge start": {**BASE, "agents": [{**BASE["agents"][0], "x0": [1e308, 0, 0, 0]}, BASE["agents"][1]]},
        "misspelt optional key": {**BASE, "vmax": 5.0},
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
