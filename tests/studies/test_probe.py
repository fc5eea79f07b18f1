"""``aam-vcg probe`` on the compact two-agent scenario (P1 and P4): regret tables, determinism, resume."""

from __future__ import annotations

import contextlib
import io
import json
import re
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import planners
from aam_vcg_env import cli
from aam_vcg_env.studies.tidy import TIDY_COLUMNS

ARGV = [
    "probe", "--scenario", "compact", "--agents", "2", "--variants", "P1,P4", "--grid", "5", "--refine-evals", "4",
]  # fmt: skip
REGRET_COLUMNS = [
    "run", "seed", "variant", "agent", "br_multiplier", "u_best", "u_truth", "regret", "regret_rel", "pays",
    "evaluations", "status_truth", "status_best",
]  # fmt: skip
SUMMARY_COLUMNS = [
    "variant", "agent_scenarios", "mean_regret", "max_regret", "mean_regret_rel", "max_regret_rel", "share_pays",
    "br_median", "br_min", "br_max", "share_br_truthful",
]  # fmt: skip


def run_cli(argv) -> str:
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert cli.main(argv) == 0
    return stdout.getvalue()


@pytest.fixture(scope="module")
def probe_first(tmp_path_factory) -> tuple[Path, str]:
    """The first run of the probe: its results directory and its standard output."""
    out = tmp_path_factory.mktemp("probe")
    return out, run_cli([*ARGV, "--workers", "1", "--out", str(out)])


@pytest.fixture(scope="module")
def probe_dir(probe_first) -> Path:
    return probe_first[0]


def summary_counts(stdout: str, kind: str) -> tuple[int, int, int]:
    """``(total, computed, from the store)`` of a study's last line:
    ``KIND: N tasks (C computed now, S from the store); results in DIR``."""
    line = stdout.strip().splitlines()[-1]
    found = re.fullmatch(rf"{kind}: (\d+) tasks \((\d+) computed now, (\d+) from the store\); results in .*", line)
    assert found, line
    return tuple(int(g) for g in found.groups())


def test_the_summary_line_adds_up(probe_first):
    """A fresh probe computes every task it counts, once: total == computed == the store's rows, none
    from the store (the search's refinement points are the same floats the tables are keyed by)."""
    out, stdout = probe_first
    total, computed, cached = summary_counts(stdout, "probe")
    with sqlite3.connect(out / "store.sqlite") as conn:
        rows = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    assert computed == total == rows and cached == 0, (total, computed, cached, rows)
    assert json.loads((out / "study.json").read_text())["tasks"] == {"total": total, "computed": total, "from_store": 0}


def test_probe_regret_tables(probe_dir):
    tidy = pd.read_parquet(probe_dir / "probe.parquet")
    regret = pd.read_parquet(probe_dir / "probe_regret.parquet")
    assert tuple(tidy.columns) == TIDY_COLUMNS
    assert not tidy.duplicated(["variant", "profile", "agent"]).any()
    assert list(pd.read_csv(probe_dir / "probe_regret.csv").columns) == REGRET_COLUMNS
    assert len(regret) == 2 * 2  # variants x agents
    assert (regret["status_truth"] == "ok").all()
    np.testing.assert_array_equal(regret["regret"], np.maximum(0.0, regret["u_best"] - regret["u_truth"]))
    np.testing.assert_allclose(regret["regret_rel"], regret["regret"] / regret["u_truth"].abs(), rtol=1e-12)
    assert regret["br_multiplier"].between(0.01, 100.0).all()
    for _, row in regret.iterrows():  # the best response is the best evaluated report
        rows = tidy[(tidy["variant"] == row["variant"]) & (tidy["agent"] == row["agent"])]
        own = rows[(rows["deviator"] == row["agent"]).fillna(False) | (rows["profile"] == "truthful")]
        assert row["u_best"] == own["utility"].max()
        assert row["u_truth"] == own.loc[own["profile"] == "truthful", "utility"].item()
        assert row["evaluations"] == len(own) >= 5
    # without transfers (P1) overstating one's weights pays; the summary counts it
    p1 = regret[regret["variant"] == "P1"]
    assert p1["pays"].any() and (p1.loc[p1["pays"], "br_multiplier"] > 1).all()
    summary = pd.read_csv(probe_dir / "probe_summary.csv")
    assert list(summary.columns) == SUMMARY_COLUMNS and summary["variant"].tolist() == ["P1", "P4"]
    for variant, g in regret.groupby("variant"):
        row = summary.set_index("variant").loc[variant]
        assert row["max_regret"] == g["regret"].max() and row["share_pays"] == g["pays"].mean()
    distribution = pd.read_csv(probe_dir / "probe_br_distribution.csv")
    assert distribution.drop(columns="variant").sum(axis=1).tolist() == [2, 2]
    for name in ("probe_curves.png", "probe_best_response.png", "probe_summary.md", "study.json"):
        assert (probe_dir / name).is_file(), name


def test_probe_with_two_workers_is_identical(probe_dir, tmp_path):
    run_cli([*ARGV, "--workers", "2", "--out", str(tmp_path), "--quiet"])
    for name in ("probe.parquet", "probe_regret.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / name), pd.read_parquet(probe_dir / name))


def test_rerun_of_a_finished_probe_does_no_solver_work(probe_dir, monkeypatch):
    calls = []
    monkeypatch.setattr(planners, "run", lambda *a, **k: calls.append(a) or pytest.fail("solver work on re-run"))
    before = json.loads((probe_dir / "study.json").read_text())["tasks"]
    stdout = run_cli([*ARGV, "--workers", "1", "--out", str(probe_dir), "--quiet"])
    assert calls == []
    after = json.loads((probe_dir / "study.json").read_text())["tasks"]
    assert after["computed"] == 0 and after["total"] == before["total"] == before["computed"]
    assert f"{after['total']} tasks (0 computed now" in stdout
