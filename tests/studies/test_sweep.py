"""``aam-vcg sweep`` on the compact scenario: tables, resume without solver work, equal backends, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import planners
from aam_vcg_env import cli
from aam_vcg_env.studies.common import StudySettings
from aam_vcg_env.studies.sweep import run_sweep
from aam_vcg_env.studies.tidy import TIDY_COLUMNS
from planners.outcome import software_versions

SWEEP = {"scenario": "compact", "n_agents": 2, "variants": ("P1", "P4"), "agent": 1, "multipliers": "LOGSPACE(-2,2,5)"}
GRID = [0.01, 0.1, 1.0, 10.0, 100.0]
AGENT_COLUMNS = ["variant", "multiplier", "utility", "gain", "true_cost", "reported_cost", "transfer", "status"]


class RunCounter:
    """Replaces ``planners.run``: counts calls, then runs the real mechanism."""

    def __init__(self, real) -> None:
        self.real, self.calls = real, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.real(*args, **kwargs)


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("sweep")


@pytest.fixture(scope="module")
def first_sweep(sweep_dir):
    """The sweep computed in this process (workers=1)."""
    return run_sweep(StudySettings(out=sweep_dir, workers=1, quiet=True), **SWEEP)


def test_sweep_tables_have_the_documented_columns(first_sweep, sweep_dir):
    tidy, agent = first_sweep.tables["sweep"], first_sweep.tables["agent"]
    assert first_sweep.total == first_sweep.computed == 10 and first_sweep.cached == 0
    assert tuple(tidy.columns) == TIDY_COLUMNS
    assert len(tidy) == 2 * len(GRID) * 2  # variants x profiles x agents
    assert not tidy.duplicated(["scenario", "variant", "profile", "agent"]).any()
    assert (tidy["deviator"] == 1).all() and tidy["is_deviator"].tolist() == [False, True] * 10
    assert sorted(set(tidy.loc[tidy["agent"] == 1, "multiplier"])) == pytest.approx(GRID)
    assert (tidy.loc[tidy["agent"] == 0, "multiplier"] == 1.0).all()
    ok = tidy[tidy["status"] == "ok"]
    assert len(ok) >= 16
    np.testing.assert_allclose(ok["utility"], -ok["true_cost"] - ok["transfer"], rtol=1e-9)
    assert (tidy.loc[tidy["variant"] == "P1", "transfer"] == 0).all()
    assert list(agent.columns) == AGENT_COLUMNS and len(agent) == 10
    assert (agent.loc[agent["multiplier"] == 1.0, "gain"] == 0).all()
    for name in ("sweep.parquet", "sweep_agent.csv", "sweep_agent.md", "sweep_utility.png", "study.json"):
        assert (sweep_dir / name).is_file(), name
    pd.testing.assert_frame_equal(pd.read_parquet(sweep_dir / "sweep.parquet"), tidy)
    manifest = json.loads((sweep_dir / "study.json").read_text())
    assert manifest["study"] == "sweep" and manifest["tasks"] == {"total": 10, "computed": 10, "from_store": 0}
    # the versions the numbers were made with, beside the commit
    assert manifest["versions"] == software_versions() and {"numpy", "piqp", "casadi"} <= set(manifest["versions"])


def test_sweep_row_reruns_alone(first_sweep):
    """Any row carries what it takes to re-run it: same numbers from the row's task."""
    from aam_vcg_env.studies.tasks import Task

    tidy = first_sweep.tables["sweep"]
    row = tidy[(tidy["variant"] == "P4") & (tidy["multiplier"] == 100.0)].iloc[0]
    outcome = Task.from_row(row).run()
    agent = int(row["agent"])
    assert outcome.utility[agent] == row["utility"] and outcome.transfer[agent] == row["transfer"]


def test_rerun_of_a_finished_sweep_does_no_solver_work(first_sweep, sweep_dir, monkeypatch):
    counter = RunCounter(planners.run)
    monkeypatch.setattr(planners, "run", counter)
    again = run_sweep(StudySettings(out=sweep_dir, workers=1, quiet=True), **SWEEP)
    assert counter.calls == 0
    assert again.computed == 0 and again.cached == again.total == 10
    pd.testing.assert_frame_equal(again.tables["sweep"], first_sweep.tables["sweep"])
    assert json.loads((sweep_dir / "study.json").read_text())["tasks"]["computed"] == 0
    # the counter does count: a new grid point in the same directory is one run per variant
    more = run_sweep(StudySettings(out=sweep_dir, workers=1, quiet=True), **{**SWEEP, "multipliers": "2"})
    assert counter.calls == more.computed == 2


def test_process_workers_give_identical_tables(first_sweep, tmp_path):
    pooled = run_sweep(StudySettings(out=tmp_path, workers=2, quiet=True), **SWEEP)
    assert pooled.computed == 10
    pd.testing.assert_frame_equal(pooled.tables["sweep"], first_sweep.tables["sweep"])
    pd.testing.assert_frame_equal(pooled.tables["agent"], first_sweep.tables["agent"])


def test_ray_backend_gives_identical_tables(first_sweep, tmp_path):
    pytest.importorskip("ray")
    settings = StudySettings(out=tmp_path, workers=2, backend="ray", quiet=True)
    on_ray = run_sweep(settings, **SWEEP)
    assert on_ray.computed == 10
    assert json.loads((tmp_path / "study.json").read_text())["settings"]["backend"] == "ray"
    pd.testing.assert_frame_equal(on_ray.tables["sweep"], first_sweep.tables["sweep"])


def test_cli_sweep_writes_csv_figures_and_snapshot(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = [
        "sweep", "--scenario", "compact", "--agents", "2", "--variant", "P4", "--agent", "1",
        "--multipliers", "0.1,10", "--workers", "1", "--out", str(out), "--csv", "--snapshot", "10",
    ]  # fmt: skip
    assert cli.main(argv) == 0
    stdout = capsys.readouterr().out
    assert "Sweep of agent 1 on compact-2" in stdout and "3 tasks (3 computed now, 0 from the store)" in stdout
    table = pd.read_csv(out / "sweep.csv")
    assert list(table.columns) == list(TIDY_COLUMNS) and len(table) == 3 * 2
    assert (out / "sweep_utility.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    gif = (out / "snapshot" / "allocation.gif").read_bytes()
    assert gif[:6] == b"GIF89a" and len(gif) > 10_000
    for name in ("trajectories.png", "corridor_agent1.png", "mixing.png", "snapshot.json"):  # agent 1 swept
        assert (out / "snapshot" / name).is_file(), name
    figures = json.loads((out / "study.json").read_text())["figures"]
    assert [f["path"] for f in figures][-1] == "snapshot/allocation.gif"
    # the second run finds everything, the snapshot included
    assert cli.main(argv) == 0
    assert "3 tasks (0 computed now, 3 from the store)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--variants", "P9"], "variants"),
        (["--multipliers", "LOGSPACE(-2,2"], "multipliers"),
        (["--agent", "5"], "agent"),
        (["--others", "1,1,1"], "others"),
        (["--scenario", "nowhere.yaml"], "scenario"),
        (["--workers", "0"], "workers"),
    ],
)
def test_cli_sweep_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, field):
    argv = ["sweep", "--scenario", "compact", "--agents", "2", "--out", str(tmp_path), *args]
    assert cli.main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aam-vcg: error:") and field in lines[0], lines
