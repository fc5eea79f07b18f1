"""The examples of docs/strategyproof.md run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "strategyproof.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


@pytest.mark.parametrize("index", range(len(python_blocks())))
def test_example_runs(index):
    assert python_blocks(), "the page has examples"
    exec(compile(python_blocks()[index], f"docs/strategyproof.md python block {index}", "exec"), {})
