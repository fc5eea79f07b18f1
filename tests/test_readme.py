"""The README's Python examples run as written and the Quick start commands are what CI runs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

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
