"""The README's Python examples run as written and the Quick start commands are what CI runs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import reference_outcomes as refs

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def quick_start_commands() -> list[str]:
    section = README.read_text().split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [b.strip() for b in re.findall(r"```(?:bash|sh)?\n(.*?)```", section, flags=re.S)]


def test_quick_start_has_main_job_and_test_command():
    commands = quick_start_commands()
    assert len(commands) >= 2
    assert all("\n" not in c for c in commands[:2]), "each Quick start block must be ONE command"
    assert "aam-vcg run" in commands[0]
    assert "pytest" in commands[1] and ".[test" in commands[1]


def test_ci_runs_the_readme_test_command():
    ci = (README.parent / ".ci" / "run").read_text()
    assert "## Quick start" in ci and "blocks[1]" in ci


@pytest.mark.parametrize("index", range(len(python_blocks())))
def test_python_example_runs(index, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # examples may write files (outcome.json)
    code = python_blocks()[index]
    exec(compile(code, f"README.md python block {index}", "exec"), {})
    assert capsys.readouterr().out.strip(), "an example should print its result"


def test_the_test_command_runs_every_test():
    """The README's (and so CI's) test command deselects nothing: no ``-m``/``-k`` filter, none in
    the pytest configuration either, and no collection hook that skips ``slow`` tests."""
    command = quick_start_commands()[1]
    pytest_args = command.split("pytest", 1)[1].split()
    assert not {"-m", "-k"} & set(pytest_args) and not any(a.startswith(("-m", "-k")) for a in pytest_args)
    config = (README.parent / "pyproject.toml").read_text().split("[tool.pytest.ini_options]", 1)[1]
    addopts = re.search(r'addopts\s*=\s*"([^"]*)"', config)
    assert addopts is None or not re.search(r"(^|\s)-(m|k)\b", addopts.group(1))
    conftest = (README.parent / "tests" / "conftest.py").read_text()
    assert "pytest_collection_modifyitems" not in conftest


def quoted_main_job() -> dict[str, float | str]:
    """The main job's summary as the README quotes it (the block after "with no options")."""
    text = README.read_text().split("`aam-vcg run` with no options (the Quick start's main job)", 1)[1]
    block = re.search(r"```text\n(.*?)```", text, flags=re.S).group(1)

    def numbers(label: str) -> list[float]:
        line = re.search(rf"^{label}\s+(.*)$", block, flags=re.M).group(1)
        return [float(x.replace(",", "")) for x in re.findall(r"-?[\d,]+\.\d+|-?\d+", line)]

    return {
        "social_valuation": numbers("social valuation")[0],
        "min_separation": numbers("min separation")[0],
        "min_separation_continuous": numbers("min separation")[1],
        "min_obstacle_clearance": numbers("min obstacle clearance")[0],
        "min_obstacle_clearance_continuous": numbers("min obstacle clearance")[1],
        "central_calls": numbers("central calls")[0],
        "safe": re.search(r"^safe\s+(\w+)", block, flags=re.M).group(1),
    }


def test_the_main_jobs_quoted_summary_holds_within_the_cross_machine_tolerance(nominal_run):
    """The quoted summary is one machine's (the README says which); on any machine a fresh run of the
    main job (paper-nominal, P4, agent 2 x100) agrees with it within the regression test's measured
    tolerance of that case (and the printed rounding): the valuation relative to ``|V|``, the margins
    in metres; the verdict and the central calls exactly."""
    quoted, outcome = quoted_main_job(), nominal_run("P4")
    limits = refs.load_tolerances()["cases"]["nominal-P4"]["limits"]
    scale = abs(outcome.social_valuation)
    assert abs(quoted["social_valuation"] - outcome.social_valuation) <= limits["valuation"] * scale + 0.05
    margins = ("min_separation", "min_separation_continuous", "min_obstacle_clearance")
    for name in (*margins, "min_obstacle_clearance_continuous"):
        assert abs(quoted[name] - getattr(outcome, name)) <= limits["margin"] + 5e-5, name
    assert quoted["safe"] == str(outcome.safe) == "True" and quoted["central_calls"] == outcome.central_calls
