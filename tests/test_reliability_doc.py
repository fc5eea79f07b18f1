"""docs/reliability.md: its examples run as written, and it covers every status and option."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import planners

DOC = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


@pytest.mark.parametrize("index", range(len(python_blocks())))
def test_example_runs(index, capsys):
    exec(compile(python_blocks()[index], f"docs/reliability.md python block {index}", "exec"), {})
    assert capsys.readouterr().out.strip(), "an example should print what it shows"


def test_every_status_is_documented_with_its_reward():
    text = DOC.read_text()
    table = text.split("## Statuses", 1)[1].split("###", 1)[0]
    for status in planners.Status:
        assert f"| `{status.value}` |" in table, status
    examples = "".join(python_blocks())
    for status in planners.Status:
        assert status.value in examples, f"no runnable example reaches {status.value}"


def test_every_option_is_in_the_validation_table():
    table = DOC.read_text().split("## Validation errors", 1)[1].split("```", 1)[0]
    for name in planners.MechanismOptions.__dataclass_fields__:
        assert f"`{name}`" in table, name


def test_the_measured_cost_is_filled_in():
    text = DOC.read_text()
    assert "MEASURED_COST_TABLE" not in text
    section = text.split("### What the default costs", 1)[1].split("## Tests", 1)[0]
    assert "paper-nominal" in section and "seed 4" in section
