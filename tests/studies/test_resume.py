"""A study killed with SIGKILL mid-way resumes without duplicate or lost rows.

A real ``python -m aam_vcg_env sweep`` process (its own session, so the kill reaches its worker
processes too) is killed once a few tasks are committed; the store must be intact, keep every
committed task, and the re-run must compute exactly the missing ones.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from aam_vcg_env.studies.common import StudySettings
from aam_vcg_env.studies.store import ResultStore
from aam_vcg_env.studies.sweep import run_sweep

VARIANTS = ("P1", "P4", "P5")
GRID = "LOGSPACE(-2,2,9)"
TOTAL = len(VARIANTS) * 9  # the grid contains 1


def stored_rows(path: Path) -> int:
    if not path.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])
    except sqlite3.OperationalError:  # the table is not created yet
        return 0


@pytest.mark.parametrize("workers", [1, 2])
def test_killed_sweep_resumes_without_duplicate_or_lost_rows(tmp_path, workers):
    out = tmp_path / "sweep"
    store_path = out / "store.sqlite"
    argv = [
        sys.executable, "-m", "aam_vcg_env", "sweep", "--scenario", "compact", "--agents", "2", "--agent", "1",
        "--variants", ",".join(VARIANTS), "--multipliers", GRID, "--workers", str(workers), "--out", str(out),
        "--quiet", "--no-figures",
    ]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))  # the modules of this process
    process = subprocess.Popen(
        argv, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 240
        while stored_rows(store_path) < 3:
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "the study never committed 3 tasks"
            time.sleep(0.02)
        os.killpg(process.pid, signal.SIGKILL)  # the driver and its worker processes
    finally:
        process.wait(timeout=60)
    assert process.returncode == -signal.SIGKILL
    assert not (out / "sweep.parquet").exists()  # killed before the tables: nothing written half

    with sqlite3.connect(store_path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    with ResultStore(out) as store:
        before = {r["key"]: r for r in store.records()}
    killed_at = len(before)
    assert 3 <= killed_at < TOTAL, f"the kill came too late to test anything ({killed_at} of {TOTAL})"
    assert all(r["status"] == "ok" for r in before.values())

    resumed = run_sweep(
        StudySettings(out=out, workers=3 - workers, quiet=True, figures=False),
        scenario="compact", n_agents=2, variants=VARIANTS, agent=1, multipliers=GRID,
    )  # fmt: skip
    assert resumed.cached == killed_at and resumed.computed == TOTAL - killed_at

    with ResultStore(out) as store:
        after = {r["key"]: r for r in store.records()}
    assert len(after) == TOTAL
    for key, record in before.items():  # finished rows were kept, not recomputed
        assert after[key]["finished_at"] == record["finished_at"] and after[key]["result"] == record["result"]
    tidy = pd.read_parquet(out / "sweep.parquet")
    assert len(tidy) == TOTAL * 2 and tidy["task_key"].nunique() == TOTAL
    assert not tidy.duplicated(["variant", "profile", "agent"]).any()
    assert set(tidy["task_key"]) == set(after)
    assert json.loads((out / "study.json").read_text())["stored_rows"] == TOTAL
