"""``aam-vcg montecarlo``: the paper's Monte Carlo protocol (``docs/design.md#scenarios``, the paper's Sec. V-C).

Run ``r`` (``r = 0 .. runs-1``) uses the seed ``s = seed + r``: ``rng = default_rng(s)`` draws a
scenario (:func:`planners.scenarios.sample`) and then a misreporter
(:func:`~planners.scenarios.sample_misreporter`), who reports ``lambda = 100`` times its
weights. Every variant evaluates the truthful and the misreport profile. The summaries use the
runs with status ``ok``:

- **social valuation** ``V = -sum_i J_i``, mean per variant and profile over the runs where
  *every* variant is ok in both profiles (the same runs for every variant, so the tiny
  differences between variants are not sampling noise), with 95% bootstrap intervals, the
  paired difference to P4, and the paper's Table II beside it (``x 1e8``);
- **the misreport's gain** ``gain = u_i(misreport) - u_i(truth)`` of the misreporter (the sign of
  every gain in the package: the sweep's, the probe's, ``reward_mode="gain"``; positive means
  lying paid; the paper's ``Delta u`` is ``-gain``), per variant over the runs where that variant
  is ok in both profiles: mean, median, the share of runs with a positive gain, the share where
  it pays beyond ``PAY_TOL``, a 95% BCa bootstrap interval of the mean
  (``scipy.stats.bootstrap``), and the paper's means in the same sign.

Outputs: ``montecarlo.parquet`` (tidy), ``montecarlo_runs.parquet`` (one row per run and variant:
social valuations, the misreporter's utilities, ``gain`` and ``gain_V``, statuses), the tables
``social_valuation`` and ``gain`` (``.csv`` / ``.md``), ``gain_hist.png``,
``social_valuation.png``, and ``snapshot/`` (trajectory, corridor and mixing figures plus
``allocation.gif`` of one chosen run).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats

import planners
from aam_vcg_env.rendering import study_figures as figures
from aam_vcg_env.studies.common import Study, StudyResult, StudySettings
from aam_vcg_env.studies.outputs import console_table, save_summary, write_table
from aam_vcg_env.studies.tasks import MONTECARLO, Task, montecarlo_case
from aam_vcg_env.studies.tidy import tidy_table
from planners import scenarios
from planners.options import check_variant

#: the paper's Table II: average social valuation (x 1e8) over its 70 runs, truthful / misreport
PAPER_SOCIAL_VALUATION = {"P2": (-3.30854, -3.3431), "P3": (-3.30907, -3.34105), "P4": (-3.30782, -3.33867)}
#: the paper's mean Delta u = u(truth) - u(misreport) of the misreporter (Sec. V-C: P1 -2.4e5, P4 2.74e6)
PAPER_DELTA_U = {"P1": -2.4e5, "P4": 2.74e6}
#: the same means in this package's sign, ``gain = u(misreport) - u(truth) = -Delta u``
PAPER_GAIN = {variant: -value for variant, value in PAPER_DELTA_U.items()}
PAPER_RUNS = 70


def bootstrap_ci(values: Sequence[float], seed: int = 0, confidence: float = 0.95) -> tuple[float, float]:
    """A BCa bootstrap interval of the mean (percentile when BCa is degenerate); NaN below 2 values."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return float("nan"), float("nan")
    if np.all(x == x[0]):
        return float(x[0]), float(x[0])
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = stats.bootstrap(
                (x,), np.mean, n_resamples=9999, confidence_level=confidence, method=method,
                rng=np.random.default_rng(seed), vectorized=True,
            )  # fmt: skip
        low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
        if np.isfinite(low) and np.isfinite(high):
            return low, high
    return float("nan"), float("nan")


def montecarlo_entries(
    runs: int, seed: int, variants: Sequence[str], n_agents: int, misreport: float, options: dict
) -> tuple[list[tuple[Task, dict]], list[dict]]:
    """The tasks of the protocol (with their labels) and one record per run (seed, misreporter)."""
    entries, records = [], []
    spec = {"name": MONTECARLO, "n_agents": n_agents}
    for run in range(runs):
        run_seed = seed + run
        problem, liar = montecarlo_case(run_seed, n_agents)
        records.append({"run": run, "seed": run_seed, "misreporter": liar})
        lam = [1.0] * problem.n_agents
        lam[liar] = misreport
        for variant in variants:
            for profile, multipliers in (("truthful", [1.0] * problem.n_agents), ("misreport", lam)):
                task = Task.make(spec, variant, multipliers, options, run_seed)
                entries.append((task, {"run": run, "profile": profile, "deviator": liar}))
    return entries, records


def run_table(tidy: pd.DataFrame) -> pd.DataFrame:
    """One row per (run, variant): social valuations, the misreporter's utilities, ``gain`` and ``gain_V``."""
    liar = tidy[tidy["is_deviator"]]
    values = ["social_valuation", "utility", "true_cost", "transfer", "status"]
    wide = liar.set_index(["run", "seed", "deviator", "variant", "profile"])[values].unstack("profile")
    wide.columns = [f"{a}_{b}" for a, b in wide.columns]
    table = wide.reset_index().rename(columns={"deviator": "misreporter"})
    table["gain"] = table["utility_misreport"] - table["utility_truthful"]
    # with the others truthful the misreporter's pivot cancels, so its gain is (up to execution)
    # the difference of the two allocations' valuations: gain_V shows it beside the gain
    table["gain_V"] = table["social_valuation_misreport"] - table["social_valuation_truthful"]
    both_ok = (table["status_truthful"] == "ok") & (table["status_misreport"] == "ok")
    table.loc[~both_ok, ["gain", "gain_V"]] = np.nan
    table["ok"] = both_ok
    columns = [
        "run", "seed", "misreporter", "variant", "social_valuation_truthful", "social_valuation_misreport",
        "utility_truthful", "utility_misreport", "gain", "gain_V", "true_cost_truthful", "true_cost_misreport",
        "transfer_truthful", "transfer_misreport", "status_truthful", "status_misreport", "ok",
    ]  # fmt: skip
    table["misreporter"] = table["misreporter"].astype("int64")
    return table.loc[:, columns].sort_values(["run", "variant"]).reset_index(drop=True)


def social_valuation_summary(runs: pd.DataFrame, variants: Sequence[str], seed: int = 0) -> tuple[pd.DataFrame, int]:
    """Per variant: means over the common ok runs, bootstrap CIs, paired differences to P4, the paper's."""
    ok = runs.set_index(["run", "variant"])["ok"].unstack("variant").reindex(columns=list(variants))
    common = ok.index[ok.fillna(False).astype(bool).all(axis=1)]
    rows = []
    sv = {
        profile: runs.set_index(["run", "variant"])[f"social_valuation_{profile}"].unstack("variant")
        for profile in ("truthful", "misreport")
    }
    for variant in variants:
        row = {"variant": variant, "runs": len(common)}
        for profile in ("truthful", "misreport"):
            values = sv[profile].loc[common, variant].to_numpy(float) if len(common) else np.array([])
            row[f"{profile}_mean"] = float(np.mean(values)) if values.size else np.nan
            row[f"{profile}_std"] = float(np.std(values, ddof=1)) if values.size > 1 else np.nan
            row[f"{profile}_ci_low"], row[f"{profile}_ci_high"] = bootstrap_ci(values, seed)
            paper = PAPER_SOCIAL_VALUATION.get(variant)
            row[f"paper_{profile}"] = np.nan if paper is None else paper[0 if profile == "truthful" else 1]
            if "P4" in variants and len(common):
                diff = values - sv[profile].loc[common, "P4"].to_numpy(float)
                row[f"{profile}_minus_P4"] = float(np.mean(diff))
                row[f"{profile}_minus_P4_ci_low"], row[f"{profile}_minus_P4_ci_high"] = bootstrap_ci(diff, seed)
        row["ok_truthful"] = int((runs[runs["variant"] == variant]["status_truthful"] == "ok").sum())
        row["ok_misreport"] = int((runs[runs["variant"] == variant]["status_misreport"] == "ok").sum())
        rows.append(row)
    return pd.DataFrame(rows), len(common)


#: a misreport *pays* when it gains more than this share of the misreporter's truthful |u|
#: (solver tolerance: QPs at 1e-9, SCP's stopping rule at 1e-7 relative)
PAY_TOL = 1e-6


def gain_summary(runs: pd.DataFrame, variants: Sequence[str], seed: int = 0) -> pd.DataFrame:
    """Per variant: statistics of the misreport's gain, ``share_positive`` (``gain > 0``, however
    small), ``share_pays`` (``gain > PAY_TOL |u_truth|``) and the mean ``gain_V``."""
    rows = []
    for variant in variants:
        chosen = runs[(runs["variant"] == variant) & runs["ok"]]
        values = chosen["gain"].to_numpy(float)
        scale = np.abs(chosen["utility_truthful"].to_numpy(float))
        low, high = bootstrap_ci(values, seed)
        rows.append(
            {
                "variant": variant,
                "runs": int(values.size),
                "mean": float(np.mean(values)) if values.size else np.nan,
                "median": float(np.median(values)) if values.size else np.nan,
                "share_positive": float(np.mean(values > 0)) if values.size else np.nan,
                "share_pays": float(np.mean(values > PAY_TOL * scale)) if values.size else np.nan,
                "gain_V_mean": float(np.mean(chosen["gain_V"].to_numpy(float))) if values.size else np.nan,
                "ci_low": low,
                "ci_high": high,
                "min": float(np.min(values)) if values.size else np.nan,
                "max": float(np.max(values)) if values.size else np.nan,
                "paper_mean": PAPER_GAIN.get(variant, np.nan),
            }
        )
    return pd.DataFrame(rows)


def _social_valuation_display(summary: pd.DataFrame) -> pd.DataFrame:
    out = pd.DataFrame({"variant": summary["variant"], "runs": summary["runs"]})
    for profile in ("truthful", "misreport"):
        out[f"{profile} (x1e8)"] = summary[f"{profile}_mean"] / 1e8
        out[f"{profile} 95% CI (x1e8)"] = [
            "-" if np.isnan(lo) else f"[{lo / 1e8:.5f}, {hi / 1e8:.5f}]"
            for lo, hi in zip(summary[f"{profile}_ci_low"], summary[f"{profile}_ci_high"], strict=True)
        ]
        out[f"paper {profile} (x1e8)"] = summary[f"paper_{profile}"]
    for profile in ("truthful", "misreport"):
        if f"{profile}_minus_P4" in summary:
            out[f"{profile} minus P4"] = summary[f"{profile}_minus_P4"]
    out["ok truthful/misreport"] = [
        f"{a}/{b}" for a, b in zip(summary["ok_truthful"], summary["ok_misreport"], strict=True)
    ]
    return out


def _gain_display(summary: pd.DataFrame) -> pd.DataFrame:
    out = summary.loc[:, ["variant", "runs", "mean", "median", "share_positive", "share_pays"]].copy()
    out = out.rename(columns={"share_pays": f"share pays (> {PAY_TOL:g} |u|)", "share_positive": "share > 0"})
    out["95% CI of mean"] = [
        "-" if np.isnan(lo) else f"[{lo:.4g}, {hi:.4g}]"
        for lo, hi in zip(summary["ci_low"], summary["ci_high"], strict=True)
    ]
    out["min"], out["max"], out["paper mean"] = summary["min"], summary["max"], summary["paper_mean"]
    out["mean gain_V"] = summary["gain_V_mean"]
    return out


def run_montecarlo(
    settings: StudySettings,
    runs: int = PAPER_RUNS,
    seed: int = 0,
    variants: Sequence[str] = planners.VARIANTS,
    n_agents: int = 3,
    misreport: float = scenarios.NOMINAL_MISREPORT,
    snapshot_run: int | None = 0,
    snapshot_variant: str | None = None,
) -> StudyResult:
    """Run (or resume) the Monte Carlo study; tables ``montecarlo``, ``runs``, ``social_valuation``, ``gain``."""
    if runs < 1:
        raise planners.ValidationError("runs", f"must be >= 1, got {runs}")
    scenarios.check_seed(seed)  # run r draws from seed + r: the first must be a valid seed
    for v in variants:
        check_variant(v, "variants")
    if not (np.isfinite(misreport) and misreport > 0):
        raise planners.ValidationError("misreport", f"must be a positive number, got {misreport}")
    if snapshot_run is not None and not 0 <= snapshot_run < runs:
        raise planners.ValidationError("snapshot_run", f"must be in 0..{runs - 1}, got {snapshot_run}")
    if snapshot_variant is None:
        snapshot_variant = "P4" if "P4" in variants else variants[-1]
    elif snapshot_variant not in variants:
        raise planners.ValidationError("snapshot_variant", f"{snapshot_variant!r} is not among {list(variants)}")
    parameters = {
        "runs": runs, "seed": seed, "variants": list(variants), "n_agents": n_agents, "misreport": misreport,
        "options": settings.options, "snapshot_run": snapshot_run, "snapshot_variant": snapshot_variant,
    }  # fmt: skip
    with Study("montecarlo", settings, parameters) as study:
        entries, _ = montecarlo_entries(runs, seed, variants, n_agents, misreport, settings.options)
        results = study.runner.run_batch([t for t, _ in entries], "montecarlo")
        tidy = tidy_table("montecarlo", entries, results)
        study.add_data(write_table(tidy, study.out / "montecarlo.parquet", csv=settings.csv))
        per_run = run_table(tidy)
        study.add_data(write_table(per_run, study.out / "montecarlo_runs.parquet", csv=settings.csv))

        sv, n_common = social_valuation_summary(per_run, variants, seed)
        du = gain_summary(per_run, variants, seed)
        sv_display, du_display = _social_valuation_display(sv), _gain_display(du)
        sv_formats = {c: ".5f" for c in sv_display.columns if "(x1e8)" in c}
        sv_formats.update({c: ",.0f" for c in sv_display.columns if "minus P4" in c})
        du_formats = {
            "mean": ",.4g",
            "median": ",.4g",
            "min": ",.4g",
            "max": ",.4g",
            "paper mean": ".3g",
            "share > 0": ".2f",
            f"share pays (> {PAY_TOL:g} |u|)": ".2f",
            "mean gain_V": ",.4g",
        }
        sv_title = (
            f"Average social valuation per variant over {n_common} common ok runs (of {runs}; paper: {PAPER_RUNS})"
        )
        sv_note = (
            "Mean of V = -sum_i J_i over the runs where every variant is ok in both profiles; the paper's Table II "
            "beside it. 'minus P4' is the paired mean difference to P4 on the same runs "
            "(> 0: higher valuation than P4)."
        )
        du_title = f"gain = u(misreport) - u(truth) of the misreporter (lambda = {misreport:g}), {runs} runs"
        du_note = (
            "Per variant over its runs with both profiles ok; a positive gain means the misreport paid. 'share > 0' is "
            f"the share of runs with gain > 0, 'share pays' the share where the gain exceeds {PAY_TOL:g} of |u(truth)| "
            "(beyond solver tolerance); the interval is a 95% BCa bootstrap interval of the mean; "
            "gain_V = V(misreport) - V(truth), which the gain equals up to execution when the pivot cancels. "
            "'paper mean' is the paper's mean Delta u = u(truth) - u(misreport) with its sign flipped (P1 and P4)."
        )
        study.add_table(save_summary(sv_display, study.out, "social_valuation", sv_title, sv_formats, sv_note))
        study.add_table(save_summary(du_display, study.out, "gain", du_title, du_formats, du_note))
        sv.to_csv(study.out / "social_valuation_raw.csv", index=False)
        if not settings.quiet:
            print(console_table(sv_display, sv_title, sv_formats))
            print(console_table(du_display, du_title, du_formats))
        if settings.figures:
            study.add_figure(
                figures.save_figure(figures.gain_figure(per_run[per_run["ok"]]), study.out / "gain_hist.png"),
                "Histograms of the misreporter's gain relative to |u(truth)| per variant",
            )
            if n_common:
                study.add_figure(
                    figures.save_figure(figures.social_valuation_figure(sv), study.out / "social_valuation.png"),
                    "Mean social valuation per variant with 95% intervals, and the paired difference to P4",
                )
            if snapshot_run is not None:
                task = next(
                    t
                    for t, labels in entries
                    if labels["run"] == snapshot_run
                    and labels["profile"] == "misreport"
                    and t.variant == snapshot_variant
                )
                study.snapshot(task, f"run {snapshot_run} (seed {seed + snapshot_run}), {snapshot_variant}, misreport")
        manifest = study.finish(len({t.key for t, _ in entries}), {"common_runs": n_common})
        study.log(
            f"{study.runner.computed} tasks computed, {study.runner.cached} from the store; results in {study.out}"
        )
        tables = {"montecarlo": tidy, "runs": per_run, "social_valuation": sv, "gain": du}
        return study.result(tables, manifest)
