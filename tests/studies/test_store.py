"""Study building blocks without solver runs: task keys, the SQLite store, tidy tables, executors, grids."""

from __future__ import annotations

import json
import math
import sqlite3

import numpy as np
import pandas as pd
import pytest

import planners
from aam_vcg_env.studies.executors import InlineExecutor, ProcessExecutor, make_executor
from aam_vcg_env.studies.montecarlo import bootstrap_ci
from aam_vcg_env.studies.outputs import markdown_table, write_table
from aam_vcg_env.studies.store import ResultStore
from aam_vcg_env.studies.sweep import parse_grid
from aam_vcg_env.studies.tasks import ERROR_STATUS, Task, error_numbers
from aam_vcg_env.studies.tidy import TIDY_COLUMNS, tidy_table

COMPACT = {"name": "compact", "n_agents": 2}


def fake_result(n: int, status: str = "ok", offset: float = 0.0) -> dict:
    """A result dict as :func:`execute_task` returns it, with made-up numbers."""
    true_cost = [100.0 + i + offset for i in range(n)]
    transfer = [1.5 * i for i in range(n)]
    return {
        "true_cost": true_cost,
        "reported_cost": list(true_cost),
        "pivot_cost": [math.nan] * n,
        "transfer": transfer,
        "utility": [-c - t for c, t in zip(true_cost, transfer, strict=True)],
        "social_valuation": -sum(true_cost),
        "min_separation": 0.61,
        "min_obstacle_clearance": 0.31,
        "safe": status == "ok",
        "central_calls": 4,
        "status": status,
        "message": "",
        "pivot_source": [],
        "elapsed_s": 0.25,
        "worker": "test:1",
    }


# -- task keys -------------------------------------------------------------------------------------
def test_task_key_ignores_spelling_but_not_content():
    base = Task.make(COMPACT, "P4", [1, 100])
    assert Task.make({"n_agents": 2, "name": "compact"}, "P4", [1.0, 100.0], {}).key == base.key
    assert Task.make(COMPACT, "P4", [1.0, (100.0, 100.0)], {"pivot": "pipeline", "workers": 2}).key == base.key
    different = [
        Task.make(COMPACT, "P1", [1, 100]),
        Task.make(COMPACT, "P4", [1, 10]),
        Task.make(COMPACT, "P4", [1, (100.0, 1.0)]),
        Task.make(COMPACT, "P4", [1, 100], {"pivot": "best"}),
        Task.make({"name": "compact", "n_agents": 3}, "P4", [1, 1, 100]),
        Task.make(COMPACT, "P4", [1, 100], seed=1),
    ]
    keys = {t.key for t in different}
    assert len(keys) == len(different) and base.key not in keys


def test_task_round_trips_through_json_and_table_rows():
    task = Task.make({"name": "paper-montecarlo", "n_agents": 3}, "P2", [1, 100, 1], {"pivot": "best"}, seed=7)
    again = Task.from_dict(json.loads(json.dumps(task.to_dict())))
    assert again == task and again.key == task.key
    frame = tidy_table("test", [(task, {"profile": "misreport", "deviator": 1})], {task.key: fake_result(3)})
    assert Task.from_row(frame.iloc[0]).key == task.key


def test_task_validation_names_the_field():
    with pytest.raises(planners.ValidationError, match="variant"):
        Task.make(COMPACT, "P9", [1, 1])
    with pytest.raises(planners.ValidationError, match="no_such_option"):
        Task.make(COMPACT, "P4", [1, 1], {"no_such_option": 1})
    with pytest.raises(planners.ValidationError, match="pivot"):
        Task.make(COMPACT, "P4", [1, 1], {"pivot": "cheapest"})


def test_montecarlo_task_rebuilds_the_protocols_scenario():
    from conftest import montecarlo_case

    problem, _, liar = montecarlo_case(3)
    task = Task.make({"name": "paper-montecarlo", "n_agents": 3}, "P4", [1, 1, 1], seed=3)
    assert planners.problem_to_dict(task.problem()) == planners.problem_to_dict(problem)
    from aam_vcg_env.studies.tasks import montecarlo_case as study_case

    assert study_case(3)[1] == liar


# -- the store ---------------------------------------------------------------------------------------
def test_store_keeps_finished_tasks_across_connections(tmp_path):
    tasks = [Task.make(COMPACT, "P4", [1, lam]) for lam in (0.1, 1.0, 10.0)]
    with ResultStore(tmp_path) as store:
        for n, task in enumerate(tasks[:2]):
            store.put(task, fake_result(2, offset=n))
        assert len(store) == 2
    with ResultStore(tmp_path / "store.sqlite") as store:
        found = store.finished(t.key for t in tasks)
        assert set(found) == {tasks[0].key, tasks[1].key}
        assert found[tasks[1].key]["true_cost"] == [101.0, 102.0]
        assert "elapsed_s" not in found[tasks[0].key]  # kept in its own column
        records = store.records()
        assert {r["key"] for r in records} == set(found) and all(r["elapsed_s"] == 0.25 for r in records)
        assert math.isnan(found[tasks[0].key]["pivot_cost"][0])  # NaN survives the round trip


def test_store_error_rows_are_retried_and_replaced(tmp_path):
    task = Task.make(COMPACT, "P4", [1, 1])
    with ResultStore(tmp_path) as store:
        store.put(task, error_numbers(2, "RuntimeError: boom") | {"elapsed_s": 0.0, "worker": "w"})
        assert store.get(task.key)["status"] == ERROR_STATUS
        assert store.finished([task.key]) == {}
        store.put(task, fake_result(2))
        assert len(store) == 1 and store.finished([task.key])[task.key]["status"] == "ok"


def test_store_transaction_is_all_or_nothing(tmp_path):
    with ResultStore(tmp_path) as store:
        with pytest.raises(RuntimeError), store._transaction() as conn:
            conn.execute(
                "INSERT INTO results (key, task, result, status, finished_at) VALUES ('k', '{}', '{}', 'ok', 0)"
            )
            raise RuntimeError("killed mid-transaction")
        assert len(store) == 0
    assert sqlite3.connect(tmp_path / "store.sqlite").execute("PRAGMA integrity_check").fetchone()[0] == "ok"


# -- tables --------------------------------------------------------------------------------------------
def test_tidy_table_has_the_documented_columns(tmp_path):
    tasks = [Task.make(COMPACT, v, [1, lam]) for v in ("P1", "P4") for lam in (1.0, 100.0)]
    entries = [(t, {"profile": f"lambda={t.multipliers[1]:g}", "deviator": 1}) for t in tasks]
    results = {t.key: fake_result(2, status="ok" if n else "stage1_failed") for n, t in enumerate(tasks)}
    frame = tidy_table("sweep", entries, results)
    assert tuple(frame.columns) == TIDY_COLUMNS
    assert len(frame) == 8 and not frame.duplicated(["variant", "profile", "agent"]).any()
    assert frame["is_deviator"].tolist() == [False, True] * 4
    assert frame.loc[frame["agent"] == 1, "multiplier"].tolist() == [1.0, 100.0, 1.0, 100.0]
    assert frame["status"].tolist()[:2] == ["stage1_failed"] * 2
    assert frame["seed"].isna().all() and str(frame["seed"].dtype) == "Int64"
    assert json.loads(frame["scenario_spec"].iloc[0]) == COMPACT
    paths = write_table(frame, tmp_path / "sweep.parquet", csv=True)
    assert [p.suffix for p in paths] == [".parquet", ".csv"]
    pd.testing.assert_frame_equal(pd.read_parquet(paths[0]), frame)
    assert list(pd.read_csv(paths[1]).columns) == list(TIDY_COLUMNS)
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary file left behind


def test_markdown_table_formats_missing_values():
    text = markdown_table(pd.DataFrame({"variant": ["P1", "P4"], "mean": [1.5, math.nan]}), {"mean": ".2f"})
    assert text.splitlines() == ["| variant | mean |", "| --- | ---: |", "| P1 | 1.50 |", "| P4 | - |"]


# -- grids, statistics, executors --------------------------------------------------------------------
def test_parse_grid():
    assert parse_grid("LOGSPACE(-2,2,5)") == pytest.approx([0.01, 0.1, 1.0, 10.0, 100.0])
    assert parse_grid("logspace(-1, 1, 3)") == pytest.approx([0.1, 1.0, 10.0])
    assert parse_grid("10, 0.5,1") == [0.5, 1.0, 10.0]
    for bad in ("LOGSPACE(-2,2", "0,1", "a,b", ""):
        with pytest.raises(planners.ValidationError, match="multipliers"):
            parse_grid(bad)


def test_bootstrap_ci_is_deterministic_and_brackets_the_mean():
    x = np.random.default_rng(1).normal(3.0, 1.0, 40)
    low, high = bootstrap_ci(x, seed=0)
    assert (low, high) == bootstrap_ci(x, seed=0)
    assert low < x.mean() < high
    assert all(math.isnan(v) for v in bootstrap_ci([1.0]))
    assert bootstrap_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)


def test_executors(tmp_path):
    inline = make_executor("local", workers=1)
    assert isinstance(inline, InlineExecutor) and inline.submit(abs, -3).result() == 3
    failing = inline.submit(int, "not a number")
    assert isinstance(failing.exception(), ValueError)
    pool = make_executor("local", workers=2)
    try:
        assert isinstance(pool, ProcessExecutor) and pool.workers == 2
        assert [f.result() for f in [pool.submit(abs, -k) for k in range(4)]] == [0, 1, 2, 3]
    finally:
        pool.shutdown()
    with pytest.raises(planners.ValidationError, match="backend"):
        make_executor("slurm")
    with pytest.raises(planners.ValidationError, match="address"):
        make_executor("local", address="ray://head:10001")
    with pytest.raises(planners.ValidationError, match="workers"):
        make_executor("local", workers=0)


def test_progress_lines_show_rate_and_eta():
    import io

    from aam_vcg_env.studies.progress import BarProgress, LineProgress, QuietProgress, make_progress

    stream = io.StringIO()
    progress = LineProgress(stream=stream, interval=0.0)
    progress.start("montecarlo", total=4, completed=1)
    for _ in range(3):
        progress.advance()
    progress.stop()
    lines = stream.getvalue().strip().splitlines()
    assert lines[0].startswith("montecarlo: 1/4 tasks, -,") and "ETA" in lines[0]
    assert lines[-1].startswith("montecarlo: 4/4 tasks,") and "task/s" in lines[-1] and "ETA 0:00:00" in lines[-1]
    assert isinstance(make_progress(quiet=True), QuietProgress)
    assert isinstance(make_progress(quiet=False), (BarProgress, LineProgress))


def test_runner_commits_each_task_before_computing_the_next(tmp_path, monkeypatch):
    """In process (workers=1) a task's row is in the store before the next task starts."""
    from aam_vcg_env.studies import runner as runner_module

    with ResultStore(tmp_path) as store:
        committed_before = []

        def fake_execute(payload):
            committed_before.append(len(store))
            return fake_result(2)

        monkeypatch.setattr(runner_module, "execute_task", fake_execute)
        tasks = [Task.make(COMPACT, "P4", [1, lam]) for lam in (0.1, 1.0, 10.0, 1.0)]  # one duplicate
        runner = runner_module.StudyRunner(store, InlineExecutor)
        results = runner.run_batch(tasks)
        assert committed_before == [0, 1, 2] and len(results) == 3 and runner.computed == 3
        again = runner_module.StudyRunner(store, lambda: pytest.fail("no executor needed"))
        stored = again.run_batch(tasks)
        assert set(stored) == set(results) and again.computed == 0 and again.cached == 3
        assert all(stored[k]["utility"] == results[k]["utility"] for k in results)
