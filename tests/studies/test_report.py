"""``aam-vcg report RESULTS_DIR``: a Markdown and a self-contained HTML report of the studies found there."""

from __future__ import annotations

import re
from pathlib import Path

from aam_vcg_env import cli
from aam_vcg_env.studies.common import StudySettings
from aam_vcg_env.studies.probe import run_probe
from aam_vcg_env.studies.sweep import run_sweep


def test_report_collects_tables_and_figures(tmp_path, capsys):
    results = tmp_path / "results"
    run_sweep(
        StudySettings(out=results / "sweep", workers=1, quiet=True),
        scenario="compact", n_agents=2, variants=("P4",), agent=1, multipliers="0.1,10", snapshot=10.0,
    )  # fmt: skip
    run_probe(
        StudySettings(out=results / "probe", workers=1, quiet=True),
        scenario="compact", n_agents=2, variants=("P4",), grid_size=3, refine=False,
    )  # fmt: skip
    (results / "empty").mkdir()  # directories without a study are ignored
    assert cli.main(["report", str(results)]) == 0
    assert capsys.readouterr().out.split() == [
        "report:",
        str(results / "report.md"),
        "report:",
        str(results / "report.html"),
    ]

    text = (results / "report.md").read_text()
    assert text.index("## Misreport sweep") < text.index("## Incentive probe")
    assert "| variant | multiplier | utility |" in text and "| variant | agent_scenarios |" in text
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert "sweep/sweep_utility.png" in links and "sweep/snapshot/allocation.gif" in links
    assert "probe/probe_best_response.png" in links
    for link in links:
        assert (results / link).is_file(), link
    html = (results / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 5 and html.count("data:image/gif;base64,") == 1
    assert "<table>" in html and "<th>variant</th>" in html and "src='sweep/" not in html


def test_report_to_another_file_and_errors(tmp_path, capsys):
    results = tmp_path / "results"
    run_sweep(
        StudySettings(out=results / "one", workers=1, quiet=True, figures=False),
        scenario="compact", n_agents=2, variants=("P1",), agent=0, multipliers="2",
    )  # fmt: skip
    out = tmp_path / "elsewhere" / "study.md"
    assert cli.main(["report", str(results), "--output", str(out), "--no-html"]) == 0
    assert out.is_file() and not out.with_suffix(".html").exists()
    assert "(`../results/one`)" in out.read_text()
    capsys.readouterr()
    for bad in (tmp_path / "elsewhere", Path(tmp_path / "missing")):
        assert cli.main(["report", str(bad)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("aam-vcg: error: results_dir"), err
