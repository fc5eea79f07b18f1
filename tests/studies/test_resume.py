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

import numpy as np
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


# -- killed again and again, inside transactions too: the resumed study equals an uninterrupted one ------------
CHILD = Path(__file__).with_name("study_child.py")
SMALL = ("P1", "P4")
SMALL_GRID = "LOGSPACE(-2,2,5)"
SMALL_TOTAL = len(SMALL) * 5


def small_sweep_argv(out: Path, workers: int = 1) -> list[str]:
    return [
        "sweep", "--scenario", "compact", "--agents", "2", "--agent", "1", "--variants", ",".join(SMALL),
        "--multipliers", SMALL_GRID, "--workers", str(workers), "--out", str(out), "--quiet", "--no-figures", "--csv",
    ]  # fmt: skip


def child(argv: list[str], **env: str) -> subprocess.Popen:
    """``study_child.py`` in a session of its own (a kill reaches its workers, never this process)."""
    environment = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p), **env)
    return subprocess.Popen(
        [sys.executable, str(CHILD), *argv],
        env=environment,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def rows(out: Path) -> dict[str, tuple]:
    """``{key: (task JSON, result JSON, status)}`` as stored (the text, so equal means bit for bit)."""
    with sqlite3.connect(out / "store.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        return {k: (t, r, s) for k, t, r, s in conn.execute("SELECT key, task, result, status FROM results")}


def assert_same_study(out: Path, reference: Path) -> None:
    """The same stored rows and the same exported tables (Parquet frames and CSV text), bit for bit."""
    assert rows(out) == rows(reference)
    for name in ("sweep.parquet",):
        pd.testing.assert_frame_equal(pd.read_parquet(out / name), pd.read_parquet(reference / name), check_exact=True)
    for name in ("sweep.csv",):
        assert (out / name).read_bytes() == (reference / name).read_bytes()


@pytest.fixture(scope="module")
def reference_sweep(tmp_path_factory) -> Path:
    """The uninterrupted run of the small sweep."""
    out = tmp_path_factory.mktemp("reference") / "sweep"
    process = child(small_sweep_argv(out))
    stdout, stderr = process.communicate(timeout=600)
    assert process.returncode == 0, stderr.decode()
    assert len(rows(out)) == SMALL_TOTAL
    return out


def test_a_study_killed_at_random_points_and_inside_transactions_resumes_to_the_same_tables(tmp_path, reference_sweep):
    """Round after round the study is killed: at a random stored task between its insert and its commit
    (the hook), or from outside after a random delay; then it runs to the end. Every kill leaves an
    intact store that keeps every committed row unchanged and never the cut-off one, and the finished
    study (rows, Parquet and CSV tables) equals the uninterrupted run bit for bit."""
    rng = np.random.default_rng(13)
    out = tmp_path / "sweep"
    before: dict[str, tuple] = {}
    kinds = []
    for kind in ("transaction", "outside", "transaction", "outside", "transaction", "to the end"):
        kill_at = int(rng.integers(1, 3)) if kind == "transaction" else 0
        process = child(small_sweep_argv(out), KILL_AT_COMMIT=str(kill_at))
        if kind == "outside":  # a random moment: after 0-2 more commits and a short random pause (0: start-up)
            # at least 3 tasks stay left, and the pause is far shorter than a task, so the kill always
            # lands before the study ends (a longer pause let a fast machine finish the sweep first)
            wanted = min(len(before) + int(rng.integers(0, 3)), SMALL_TOTAL - 3)
            deadline = time.monotonic() + 600
            while stored_rows(out / "store.sqlite") < wanted and process.poll() is None:
                assert time.monotonic() < deadline, "the study stopped committing"
                time.sleep(0.005)
            time.sleep(float(rng.uniform(0.0, 0.02)))
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
        _, stderr = process.communicate(timeout=600)
        after = rows(out) if (out / "store.sqlite").exists() else {}
        assert all(after.get(key) == row for key, row in before.items()), "a committed row changed or vanished"
        if kind == "to the end":
            assert process.returncode == 0, stderr.decode()
            break
        if process.returncode == 0:  # finished before the kill came: nothing left to interrupt
            pytest.fail(f"round {kind!r} finished the study ({len(after)} rows): the kills came too late")
        assert process.returncode == -signal.SIGKILL, stderr.decode()
        if kind == "transaction":  # the cut-off transaction left nothing: exactly kill_at - 1 new rows
            assert len(after) == len(before) + kill_at - 1, (len(before), kill_at, len(after))
        assert not (out / "sweep.parquet").exists()
        kinds.append(kind)
        before = after
    assert kinds == ["transaction", "outside", "transaction", "outside", "transaction"]
    assert len(before) < SMALL_TOTAL  # the last run had something left to compute
    assert_same_study(out, reference_sweep)


def test_two_studies_writing_one_store_at_once_lose_and_duplicate_nothing(tmp_path, reference_sweep):
    """Two processes run the same sweep into one results directory at the same time, each holding the
    write lock a while in every transaction: both finish, the store has every task once, and its rows
    and tables equal the uninterrupted run's."""
    out = tmp_path / "sweep"
    processes = [child(small_sweep_argv(out), SLEEP_IN_COMMIT="0.2") for _ in range(2)]
    for process in processes:
        _, stderr = process.communicate(timeout=900)
        assert process.returncode == 0, stderr.decode()
    with sqlite3.connect(out / "store.sqlite") as conn:
        keys = [k for (k,) in conn.execute("SELECT key FROM results")]
    assert len(keys) == len(set(keys)) == SMALL_TOTAL
    assert_same_study(out, reference_sweep)


@pytest.mark.parametrize("damage", ["not sqlite", "truncated", "another schema"])
def test_a_corrupted_store_is_one_line_naming_the_file(tmp_path, reference_sweep, damage, capsys):
    from aam_vcg_env import cli

    out = tmp_path / "sweep"
    out.mkdir()
    store = out / "store.sqlite"
    if damage == "not sqlite":
        store.write_bytes(b"this is not a database\n" * 200)
    elif damage == "truncated":  # a real store cut in the middle of its pages
        with sqlite3.connect(reference_sweep / "store.sqlite") as conn:
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        data = (reference_sweep / "store.sqlite").read_bytes()
        store.write_bytes(data[:100] + bytes(len(data) // 2) + data[100 + len(data) // 2 :])
    else:
        with sqlite3.connect(store) as conn:
            conn.execute("CREATE TABLE results (key TEXT PRIMARY KEY, value TEXT)")
    assert cli.main(small_sweep_argv(out)) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aam-vcg: error: "), captured.err
    assert str(store) in lines[0] and "Traceback" not in captured.err


def test_a_store_of_the_sampled_only_default_is_refused_not_mixed(tmp_path, reference_sweep, capsys):
    """Schema 1 stores were written while sampled-only safety was the default; their task keys do not
    say so, so resuming one would mix the two semantics. It is refused with its schema named."""
    from aam_vcg_env import cli

    out = tmp_path / "sweep"
    out.mkdir()
    store = out / "store.sqlite"
    store.write_bytes((reference_sweep / "store.sqlite").read_bytes())
    with sqlite3.connect(store) as conn:
        conn.execute("UPDATE meta SET value = '1' WHERE name = 'schema'")
    assert cli.main(small_sweep_argv(out)) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(store) in err and "store schema 1" in err, err
