"""``aam-vcg bench``: the table, the JSON it writes (keys, strictness) and the quality columns.

Timings are never asserted (they live in ``benchmarks/results``); only that they were measured."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import planners
from aam_vcg_env import cli
from aam_vcg_env.benchmark import PAPER_TABLE_I, report_json, run_benchmark, solve_counts
from planners.outcome import software_versions
from planners.results import SolveRecord

ROW_KEYS = {
    "n_agents",
    "mechanism_s",
    "stage1_s",
    "agent_qp_s",
    "baseline_stage1_s",
    "central_calls",
    "stage1_iterations",
    "fallbacks",
    "peak_rss_mb",
}


@pytest.fixture(scope="module")
def two_agent_report():
    return run_benchmark([2], repeats=1, baseline=True)


def test_report_rows_carry_the_pinned_keys(two_agent_report):
    (row,) = two_agent_report["rows"]
    assert ROW_KEYS <= set(row)
    assert row["n_agents"] == 2 and row["status"] == "ok"
    assert row["central_calls"] == 2**2 + 2 * 2 + 2  # N^2 + 2N + 2 central calls of P4
    for key in ("mechanism_s", "stage1_s", "agent_qp_s", "baseline_stage1_s"):
        assert math.isfinite(row[key]) and row[key] > 0, key
    assert row["stage1_iterations"] >= 1 and row["peak_rss_mb"] > 0
    # the baseline is compared on its own (sampled-only) problem, the mechanism plans between the samples
    assert row["baseline_ratio"] == pytest.approx(row["baseline_stage1_s"] / row["stage1_sampled_s"])
    assert row["fallbacks"] == row["ipopt_fallbacks"] + row["elastic_qps"] >= 0 and row["qp_retries"] >= 0
    # the quality guard beside the timing: the fast Stage 1 within 0.1 % of the Opti baseline or better
    assert row["stage1_objective_gap"] <= 1e-3
    # the critical path with a worker per pipeline: the longer of the allocation and the slowest pipeline
    assert 0 < row["pipeline_max_s"] <= row["pivot_s"] and 0 < row["allocation_s"] < row["mechanism_s"]
    assert 0 < row["dispatch_s"] < 1.0
    # in one process the pipelines are the transfers' time, and the run their sum with the allocation
    assert row["pipeline_max_s"] <= row["pipeline_total_s"] <= row["pivot_s"]
    assert row["one_process_s"] == pytest.approx(row["allocation_s"] + row["pipeline_total_s"] + row["execution_s"])
    assert row["one_process_s"] <= row["mechanism_s"]
    assert row["critical_path_s"] == pytest.approx(
        max(row["allocation_s"], row["pipeline_max_s"]) + row["dispatch_s"] + row["execution_s"]
    )
    assert {"machine", "date", "repetitions"} <= set(two_agent_report)
    assert two_agent_report["repetitions"] == 1
    assert two_agent_report["paper_table_I"]["3"]["central_s"] == PAPER_TABLE_I[3][0]


def test_cli_bench_writes_strict_json_and_prints_the_table(tmp_path, capsys):
    path = tmp_path / "bench.json"
    assert cli.main(["bench", "--agents", "2", "--repeats", "1", "--no-baseline", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "P4 mechanism with transfers" in out and "paper central" in out
    text = path.read_text()
    assert "NaN" not in text
    report = json.loads(text)
    (row,) = report["rows"]
    assert row["baseline_stage1_s"] is None and row["baseline_ratio"] is None  # skipped, not NaN
    assert report["options"] == {"workers": 1}  # no mechanism flag given: the planner's defaults


def test_cli_bench_takes_the_mechanism_flags(tmp_path):
    path = tmp_path / "bench.json"
    argv = ["bench", "--agents", "2", "--repeats", "1", "--no-baseline", "--sampled-safety", "--json", str(path)]
    assert cli.main([*argv, "--stage1-solver", "scp"]) == 0
    report = json.loads(path.read_text())
    assert report["options"] == {"inter_sample_safety": False, "stage1_solver": "scp", "workers": 1}


def test_solve_counts_read_fallbacks_and_elastic_qps_from_the_records():
    records = [
        SolveRecord("stage1", True, "converged (2 elastic QPs, 1 fine QPs retried coarse)", 12, 0.1),
        SolveRecord("stage1", True, "ipopt after scp (max_iterations; 3 elastic QPs): Solve_Succeeded", 30, 1.0),
        SolveRecord("stage1", True, "converged", 8, 0.1),
        SolveRecord("execution", True, "solved", 9, 0.01),
        SolveRecord("stage2", True, "piqp_floor after piqp (max iterations reached): solved", 9, 0.9),
        SolveRecord("final", True, "ipopt after piqp_floor (x) after piqp (y): Solve_Succeeded", 9, 0.9),
    ]
    assert solve_counts(records) == (12, 2, 5, 1)


def test_report_json_nulls_non_finite_numbers():
    assert json.loads(report_json({"rows": [{"a": float("nan"), "b": [1.0, float("inf")]}]})) == {
        "rows": [{"a": None, "b": [1.0, None]}]
    }


def test_p6_rows_sit_beside_p4_with_the_ratio():
    """``--variants P4,P6``: one row per variant, P6's time per step over P4's of the same N; no
    Stage-1 baseline for P6 (it runs no Stage 1 on the reports)."""
    report = run_benchmark([2], repeats=1, baseline=True, variants=("P4", "P6"))
    p4, p6 = report["rows"]
    assert (p4["variant"], p6["variant"]) == ("P4", "P6") and report["variants"] == ["P4", "P6"]
    assert p4["p4_ratio"] == 1.0
    assert p6["p4_ratio"] == pytest.approx(p6["mechanism_s"] / p4["mechanism_s"])
    assert p6["status"] == "ok" and math.isnan(p6["baseline_stage1_s"]) and math.isfinite(p4["baseline_stage1_s"])
    assert p6["build_s"] > 0  # the first step builds the reference range
    assert p6["central_calls"] < p4["central_calls"]


@pytest.mark.parametrize(
    ("argv", "field"),
    [(["--agents", "1"], "agents"), (["--repeats", "-1"], "repeats"), (["--variants", "P4,P9"], "variants")],
)
def test_cli_bench_rejects_bad_sizes(argv, field, capsys):
    assert cli.main(["bench", *argv]) == 2
    assert field in capsys.readouterr().err


def test_repeats_zero_times_the_first_run(tmp_path):
    """``--repeats 0`` (large N): one run, the first, builds included; no build time apart."""
    path = tmp_path / "bench.json"
    assert cli.main(["bench", "--agents", "2", "--repeats", "0", "--no-baseline", "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    (row,) = report["rows"]
    assert row["build_s"] is None and row["mechanism_s"] > 0 and row["status"] == "ok"
    # the checkout timed is named: the package's own tree, its commit when it is a git checkout
    assert report["code"]["code_path"] == str(Path(planners.__file__).resolve().parents[1])
    assert set(report["code"]) == {"code_path", "git_commit", "git_dirty", "versions"}
    assert report["code"]["versions"] == software_versions()
