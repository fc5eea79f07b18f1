"""docs/tutorial.py, the "Does lying pay?" notebook, runs cell by cell as Jupyter runs it.

jupytext turns the percent-format script into a notebook and nbclient executes it in a fresh
kernel, so a cell that raises (an API the tutorial uses changed, a printed claim it asserts no
longer holds) fails here. The notebook's own assertions (the outcome identities) and the checks
below (every code cell printed its time, P1 pays, P6 does not) keep its text honest.
"""

from __future__ import annotations

from pathlib import Path

import pytest

jupytext = pytest.importorskip("jupytext")
nbclient = pytest.importorskip("nbclient")

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.py"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    notebook = jupytext.read(TUTORIAL)
    work = tmp_path_factory.mktemp("tutorial")
    client = nbclient.NotebookClient(
        notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": work}}
    )
    client.execute()
    return notebook


def outputs(cell) -> str:
    return "".join(o.get("text", "") for o in cell.get("outputs", []) if o.get("output_type") == "stream")


def test_the_tutorial_runs_and_every_code_cell_reports_its_time(executed):
    code = [c for c in executed.cells if c.cell_type == "code"]
    assert len(code) >= 6
    timed = [c for c in code if "took(t0)" in c.source]
    assert len(timed) >= 5 and all("[cell took" in outputs(c) for c in timed)
    assert "whole tutorial:" in outputs(code[-1])


def test_the_tutorial_shows_what_its_text_says(executed):
    text = "".join(outputs(c) for c in executed.cells if c.cell_type == "code")
    assert "P1: largest gain on the grid" in text and "-> lying pays" in text.split("P4:")[0]
    assert "P6: largest gain on the grid" in text
    assert text.split("P6: largest gain on the grid", 1)[1].split("\n", 1)[0].endswith("does not pay")
    mass = float(text.split("mass on overstating (lambda > 1):", 1)[1].split()[0])
    assert mass > 0.5, "under P1 the short PPO run should lean towards overstating, as the text says"
