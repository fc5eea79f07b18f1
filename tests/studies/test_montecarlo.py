"""``aam-vcg montecarlo`` on two Monte Carlo runs (seeds 1 and 2, P1 and P4): the protocol, the tables, resume."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import montecarlo_case

import planners
from aam_vcg_env import cli
from aam_vcg_env.studies.store import ResultStore
from aam_vcg_env.studies.tasks import build_problem
from aam_vcg_env.studies.tidy import TIDY_COLUMNS
from planners import scenarios

SEED, RUNS, VARIANTS = 1, 2, ("P1", "P4")
ARGV = [
    "montecarlo", "--runs", str(RUNS), "--seed", str(SEED), "--variants", ",".join(VARIANTS),
    "--workers", "2", "--no-snapshot", "--csv",
]  # fmt: skip
SV_COLUMNS = [
    "variant", "runs", "truthful (x1e8)", "truthful 95% CI (x1e8)", "paper truthful (x1e8)", "misreport (x1e8)",
    "misreport 95% CI (x1e8)", "paper misreport (x1e8)", "truthful minus P4", "misreport minus P4",
    "ok truthful/misreport",
]  # fmt: skip
DU_COLUMNS = [
    "variant", "runs", "mean", "median", "share > 0", "share pays (> 1e-06 |u|)", "95% CI of mean", "min", "max",
    "paper mean", "mean gain_V",
]  # fmt: skip


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("montecarlo")
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert cli.main([*ARGV, "--out", str(out)]) == 0
    return out, stdout.getvalue()


def test_montecarlo_follows_the_protocol(study):
    out, _ = study
    tidy = pd.read_parquet(out / "montecarlo.parquet")
    assert tuple(tidy.columns) == TIDY_COLUMNS
    assert len(tidy) == RUNS * len(VARIANTS) * 2 * 3  # runs x variants x profiles x agents
    assert not tidy.duplicated(["run", "variant", "profile", "agent"]).any()
    for run in range(RUNS):
        problem, lam, liar = montecarlo_case(SEED + run)  # the test suite's own protocol
        rows = tidy[tidy["run"] == run]
        assert (rows["seed"] == SEED + run).all() and (rows["deviator"] == liar).all()
        misreport = rows[rows["profile"] == "misreport"].sort_values(["variant", "agent"])
        assert misreport["multiplier"].tolist() == lam * len(VARIANTS)
        assert (rows.loc[rows["profile"] == "truthful", "multiplier"] == 1.0).all()
        spec = json.loads(rows["scenario_spec"].iloc[0])
        assert spec == {"name": "paper-montecarlo", "n_agents": 3}
        assert planners.problem_to_dict(build_problem(spec, SEED + run)) == planners.problem_to_dict(problem)
    assert lam[liar] == scenarios.NOMINAL_MISREPORT


def test_montecarlo_tables(study):
    out, stdout = study
    tidy = pd.read_parquet(out / "montecarlo.parquet")
    runs = pd.read_parquet(out / "montecarlo_runs.parquet")
    assert len(runs) == RUNS * len(VARIANTS) and runs["ok"].all(), runs[["status_truthful", "status_misreport"]]
    liar = tidy[tidy["is_deviator"]].set_index(["run", "variant", "profile"])["utility"]
    for _, row in runs.iterrows():
        # the misreport's gain, the sign of every gain in the package: > 0 when lying paid
        expected = liar[(row["run"], row["variant"], "misreport")] - liar[(row["run"], row["variant"], "truthful")]
        assert row["gain"] == expected
        assert row["gain_V"] == row["social_valuation_misreport"] - row["social_valuation_truthful"]
    assert (runs.loc[runs["variant"] == "P1", ["transfer_truthful", "transfer_misreport"]] == 0).all().all()

    sv = pd.read_csv(out / "social_valuation.csv")
    assert list(sv.columns) == SV_COLUMNS and sv["variant"].tolist() == list(VARIANTS)
    assert sv.loc[1, "paper truthful (x1e8)"] == -3.30782 and sv.loc[1, "paper misreport (x1e8)"] == -3.33867
    assert np.isnan(sv.loc[0, "paper truthful (x1e8)"])  # the paper has no P1 column
    assert sv.loc[1, "truthful minus P4"] == 0 and (sv["runs"] == RUNS).all()
    means = runs.groupby("variant")["social_valuation_truthful"].mean() / 1e8
    np.testing.assert_allclose(sv.set_index("variant")["truthful (x1e8)"], means[list(VARIANTS)], rtol=1e-12)

    du = pd.read_csv(out / "gain.csv")
    # the paper's mean Delta u = u(truth) - u(misreport) (P1 -2.4e5, P4 2.74e6), in the gain's sign
    assert list(du.columns) == DU_COLUMNS and du["paper mean"].tolist() == [2.4e5, -2.74e6]
    for variant, g in runs.groupby("variant"):
        row = du.set_index("variant").loc[variant]
        assert row["mean"] == pytest.approx(g["gain"].mean(), rel=1e-12)
        assert row["median"] == pytest.approx(g["gain"].median(), rel=1e-12)
        assert row["share > 0"] == pytest.approx((g["gain"] > 0).mean())
        pays = g["gain"] > 1e-6 * g["utility_truthful"].abs()
        assert row["share pays (> 1e-06 |u|)"] == pytest.approx(pays.mean())
        assert row["mean gain_V"] == pytest.approx(g["gain_V"].mean(), rel=1e-12)
    for name in ("social_valuation.md", "gain.md", "gain_hist.png", "social_valuation.png", "montecarlo.csv"):
        assert (out / name).is_file(), name
    assert not (out / "snapshot").exists()
    assert "Average social valuation per variant" in stdout and "gain = u(misreport) - u(truth)" in stdout


def test_rerun_of_a_finished_montecarlo_does_no_solver_work(study, monkeypatch, capsys):
    out, _ = study
    calls = []
    monkeypatch.setattr(planners, "run", lambda *a, **k: calls.append(a) or pytest.fail("solver work on re-run"))
    before = pd.read_parquet(out / "montecarlo.parquet")
    # one worker: a task missing from the store would run in this process, through the patched planners.run
    assert cli.main([*ARGV, "--out", str(out), "--quiet", "--workers", "1"]) == 0
    assert calls == []
    assert "8 tasks (0 computed now, 8 from the store)" in capsys.readouterr().out
    manifest = json.loads((out / "study.json").read_text())
    assert manifest["tasks"] == {"total": 8, "computed": 0, "from_store": 8}
    pd.testing.assert_frame_equal(pd.read_parquet(out / "montecarlo.parquet"), before)


def test_montecarlo_bad_input(tmp_path, capsys):
    for args, field in ((["--runs", "0"], "runs"), (["--variants", "P1,P7"], "variants"), (["--seed", "x"], None)):
        if field is None:  # argparse's own error: usage and exit status 2
            with pytest.raises(SystemExit) as exc:
                cli.main(["montecarlo", *args])
            assert exc.value.code == 2
            continue
        assert cli.main(["montecarlo", "--out", str(tmp_path), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and field in err[0], err


def test_the_summary_line_adds_up(study):
    """A fresh study computes every task it counts, once: ``8 tasks (8 computed now, 0 from the store)``,
    as many as the store's rows and the manifest's total."""
    out, stdout = study
    line = stdout.strip().splitlines()[-1]
    assert line.startswith(
        f"montecarlo: {RUNS * len(VARIANTS) * 2} tasks ({RUNS * len(VARIANTS) * 2} computed now, 0 "
    ), line
    with ResultStore(out) as store:
        assert len(store) == RUNS * len(VARIANTS) * 2
