"""``aam-vcg probe``: empirical incentive compatibility (a regret measure in the spirit of RegretNet).

For each scenario, variant and agent ``i``, with the others truthful, the best-response
multiplier ``lambda_i^BR`` is searched over ``[lambda_min, lambda_max]`` by
:func:`aam_vcg_env.studies.search.search_best_response` (a log grid, then a bounded Brent refinement
in ``log10 lambda``), and the regret is ``max(0, u_i(lambda^BR) - u_i(1))``, absolute and relative
to ``|u_i(1)|``. A misreport *pays* when the relative regret exceeds ``pay_tol`` (default
``1e-6``, above the solvers' tolerance noise). A failed run counts as the environment's failure
utility ``failure_utility * s_i`` (``s_i`` the agent's cost along the Stage-1 initial guess).

Every evaluation is one task of the store: the grid points of all searches run first as one
batch; the refinements then run as concurrent searches (threads) sharing the executor. The
search is deterministic given the utilities, so a re-run replays it from the store.

Scenarios: ``paper-montecarlo`` draws ``scenarios`` of them from the seeds ``seed .. seed+K-1``
(the Monte Carlo protocol's draws); any other scenario (a name or a file) is one scenario.

Outputs: ``probe.parquet`` (tidy, every evaluated profile), ``probe_regret.parquet`` and the
tables ``probe_regret`` (per scenario, variant and agent), ``probe_summary`` (per variant: mean
and max regret, share where a misreport pays, best-response multipliers) and
``probe_br_distribution``; figures ``probe_curves.png`` and ``probe_best_response.png``. With
``profile`` (``aam-vcg probe --profile``) the others report that profile instead of the truth;
``probe_gains`` (and ``.parquet``) and ``probe_nashconv`` hold each agent's best-response gain over
its report in the profile and their sum (:mod:`aam_vcg_env.studies.exploitability`).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd

import planners
from aam_vcg_env.rendering import study_figures as figures
from aam_vcg_env.rewards import USABLE_STATUSES, utility_scale
from aam_vcg_env.studies.common import Study, StudyResult, StudySettings
from aam_vcg_env.studies.executors import default_workers
from aam_vcg_env.studies.exploitability import gains_table, nash_conv_table, resolve_profile
from aam_vcg_env.studies.outputs import console_table, save_summary, write_table
from aam_vcg_env.studies.search import BestResponseResult, check_search_settings, search_best_response
from aam_vcg_env.studies.tasks import MONTECARLO, Task, build_problem, scenario_spec
from aam_vcg_env.studies.tidy import tidy_table
from planners.options import check_variant

_USABLE = tuple(s.value for s in USABLE_STATUSES)
#: BR multiplier classes of the distribution table (in log10 lambda)
BR_BINS = (
    ("< 0.1", -np.inf, -1.0),
    ("0.1 - 1", -1.0, 0.0),
    ("1 (truthful)", 0.0, 0.0),
    ("1 - 10", 0.0, 1.0),
    ("> 10", 1.0, np.inf),
)


def grid_multipliers(multiplier_range: Sequence[float], grid_size: int) -> list[float]:
    """The grid :func:`search_best_response` evaluates (the same floats), plus the truthful 1."""
    lo, hi = (float(np.log10(v)) for v in multiplier_range)
    values = [10.0 ** float(np.clip(g, lo, hi)) for g in np.linspace(lo, hi, grid_size)]
    return sorted(set(values) | {1.0})


def _profile_label(agent: int, lam: float, base: np.ndarray | None = None) -> str:
    if base is None or np.all(base == 1.0):
        return "truthful" if lam == 1.0 else f"agent{agent}:lambda={lam:.6g}"
    return "profile" if lam == base[agent] else f"profile+agent{agent}:lambda={lam:.6g}"


def run_probe(
    settings: StudySettings,
    n_scenarios: int = 5,
    seed: int = 0,
    scenario: str = MONTECARLO,
    n_agents: int | None = None,
    variants: Sequence[str] = ("P4",),
    multiplier_range: Sequence[float] = (0.01, 100.0),
    grid_size: int = 9,
    refine: bool = True,
    refine_tol: float = 0.02,
    max_refine_evals: int = 12,
    failure_utility: float = -10.0,
    pay_tol: float = 1e-6,
    profile: str | Sequence[float] | None = None,
) -> StudyResult:
    """Run (or resume) the probe; tables ``probe`` (tidy), ``regret``, ``summary``, ``distribution``,
    ``gains`` and ``nash_conv`` (best responses against ``profile``, see
    :func:`aam_vcg_env.studies.exploitability.resolve_profile`; truthful by default)."""
    for v in variants:
        check_variant(v, "variants")
    lo, hi = check_search_settings(multiplier_range, grid_size, refine_tol, max_refine_evals, pay_tol)
    if n_scenarios < 1:
        raise planners.ValidationError("scenarios", f"must be >= 1, got {n_scenarios}")
    spec = scenario_spec(scenario, n_agents)
    if spec["name"] == MONTECARLO:
        spec.setdefault("n_agents", 3)
        cases = [(k, seed + k) for k in range(n_scenarios)]
    else:
        cases = [(0, None)]
    problems = {k: build_problem(spec, s) for k, s in cases}
    base = resolve_profile(profile, problems)  # the others' reports in every search (truthful by default)
    parameters = {
        "scenario": spec, "scenarios": len(cases), "seed": seed if spec["name"] == MONTECARLO else None,
        "variants": list(variants), "range": [lo, hi], "grid": grid_size, "refine": refine,
        "refine_tol": refine_tol, "max_refine_evals": max_refine_evals, "failure_utility": failure_utility,
        "pay_tol": pay_tol, "options": settings.options,
    }  # fmt: skip
    if profile is not None:
        parameters["profile"] = {"spec": str(profile), "multipliers": {str(k): v.tolist() for k, v in base.items()}}
    with Study("probe", settings, parameters) as study:
        if spec["name"] != MONTECARLO and n_scenarios > 1:
            study.log(f"{spec['name']} is a single scenario: probing it once (--scenarios applies to {MONTECARLO})")
        grid = grid_multipliers((lo, hi), grid_size)
        searches = [(k, s, v, i) for k, s in cases for v in variants for i in range(problems[k].n_agents)]

        def task_of(k, s, variant, agent, lam) -> Task:
            reports = [float(x) for x in base[k]]
            reports[agent] = float(lam)
            return Task.make(spec, variant, reports, settings.options, s)

        batch = [task_of(k, s, v, i, lam) for k, s, v, i in searches for lam in sorted({*grid, base[k][i]})]
        study.runner.run_batch(batch, "probe grid")

        scales = {k: utility_scale(p) for k, p in problems.items()}
        progress = study.runner.progress
        budget = max_refine_evals + 1
        lock = threading.Lock()

        def search(k, s, variant, agent) -> BestResponseResult:
            extra = 0

            def utility_of(lam: float) -> float:
                nonlocal extra
                result = study.runner.evaluate(task_of(k, s, variant, agent, lam), advance=False)
                if lam not in grid:
                    extra += 1
                    with lock:
                        progress.advance()
                u = result["utility"][agent]
                if result["status"] in _USABLE and u is not None and np.isfinite(u):
                    return float(u)
                return float(failure_utility * scales[k][agent])

            found = search_best_response(
                utility_of, (lo, hi), grid_size, refine=refine, refine_tol=refine_tol,
                max_refine_evals=max_refine_evals, agent=agent,
            )  # fmt: skip
            if refine:
                with lock:
                    progress.add_total(extra - budget)
            return found

        workers = settings.workers or default_workers()
        threads = max(1, min(len(searches), 2 * workers))
        if refine:
            progress.start("probe refine", total=len(searches) * budget, completed=0)
        try:
            with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="probe") as pool:
                found = list(pool.map(lambda args: search(*args), searches))
        finally:
            if refine:
                progress.stop()

        entries = []
        for (k, s, v, i), br in zip(searches, found, strict=True):
            for lam in sorted({*br.multipliers, base[k][i]}):
                deviator = None if lam == base[k][i] else i
                label = _profile_label(i, lam, base[k])
                entries.append((task_of(k, s, v, i, lam), {"run": k, "profile": label, "deviator": deviator}))
        results = {t.key: study.runner.evaluate(t) for t, _ in entries}
        tidy = tidy_table("probe", entries, results)
        study.add_data(write_table(tidy, study.out / "probe.parquet", csv=settings.csv))

        regret = regret_table(searches, found, problems, task_of, results, pay_tol)
        study.add_data(write_table(regret, study.out / "probe_regret.parquet", csv=settings.csv))
        utility_at = _profile_utility(task_of, results, base, scales, failure_utility)
        gains = gains_table(searches, found, base, utility_at)
        study.add_data(write_table(gains, study.out / "probe_gains.parquet", csv=settings.csv))
        nash = nash_conv_table(gains)
        summary = summary_table(regret, refine_tol)
        distribution = distribution_table(regret, refine_tol)
        curves = curve_table(searches, found)

        regret_formats = {
            "br_multiplier": ".4g",
            "u_best": ",.1f",
            "u_truth": ",.1f",
            "regret": ",.4g",
            "regret_rel": ".3g",
        }
        summary_formats = {c: ".4g" for c in summary.columns if c not in ("variant", "agent_scenarios")}
        summary_formats["share_pays"] = ".2f"
        what = f"{len(cases)} scenario(s) of {spec['name']}"
        titles = {
            "probe_summary": f"Probe summary per variant ({what}, others truthful)",
            "probe_regret": f"Best response and regret per scenario and agent ({what})",
            "probe_br_distribution": "Distribution of best-response multipliers (agent-scenarios per class)",
        }
        note = (
            f"regret = max(0, u_best - u_truth); regret_rel = regret / |u_truth|; a misreport pays when regret_rel > "
            f"{pay_tol:g}. Search over [{lo:g}, {hi:g}]: {grid_size}-point log grid"
            + (
                f", then Brent refinement (tol {refine_tol:g} in log10, at most {max_refine_evals} evaluations)."
                if refine
                else "."
            )
        )
        study.add_table(
            save_summary(summary, study.out, "probe_summary", titles["probe_summary"], summary_formats, note)
        )
        what_profile = "truthful" if profile is None else f"--profile {profile}"
        nash_title = f"NashConv of the {what_profile} profile: sum of the agents' best-response gains ({what})"
        gains_title = f"Best-response gains against the {what_profile} profile ({what})"
        gains_formats = {**regret_formats, "profile_multiplier": ".4g", "u_profile": ",.1f", "gain": ",.4g"}
        nash_formats = {"nash_conv": ",.4g", "nash_conv_rel": ".3g", "max_gain": ",.4g"}
        study.add_table(save_summary(gains, study.out, "probe_gains", gains_title, gains_formats))
        study.add_table(save_summary(nash, study.out, "probe_nashconv", nash_title, nash_formats))
        regret_display = regret.drop(columns=["scenario"])
        study.add_table(save_summary(regret_display, study.out, "probe_regret", titles["probe_regret"], regret_formats))
        study.add_table(save_summary(distribution, study.out, "probe_br_distribution", titles["probe_br_distribution"]))
        if not settings.quiet:
            print(console_table(summary, titles["probe_summary"], summary_formats))
            print(console_table(regret_display, titles["probe_regret"], regret_formats))
            print(console_table(distribution, titles["probe_br_distribution"]))
            print(console_table(gains, gains_title, gains_formats))
            print(console_table(nash, nash_title, nash_formats))
        if settings.figures:
            study.add_figure(
                figures.save_figure(figures.probe_curves_figure(curves), study.out / "probe_curves.png"),
                "Relative utility gain of each agent's misreport, per scenario and variant",
            )
            study.add_figure(
                figures.save_figure(
                    figures.best_response_figure(regret, (lo, hi)), study.out / "probe_best_response.png"
                ),
                "Best-response multipliers and relative regret",
            )
        manifest = study.finish(len({t.key for t, _ in entries}))
        study.log(
            f"{study.runner.computed} tasks computed, {study.runner.cached} from the store; results in {study.out}"
        )
        tables = {"probe": tidy, "regret": regret, "summary": summary, "distribution": distribution, "curves": curves}
        tables.update(gains=gains, nash_conv=nash)
        return study.result(tables, manifest)


def _profile_utility(task_of, results, base, scales, failure_utility: float):
    """``(k, s, variant, agent) -> u_i`` at the profile (a failed run counts as the failure utility)."""

    def utility_at(k, s, variant, agent) -> float:
        result = results[task_of(k, s, variant, agent, base[k][agent]).key]
        u = result["utility"][agent]
        if result["status"] in _USABLE and u is not None and np.isfinite(u):
            return float(u)
        return float(failure_utility * scales[k][agent])

    return utility_at


def regret_table(searches, found, problems, task_of, results, pay_tol: float) -> pd.DataFrame:
    rows = []
    for (k, s, v, i), br in zip(searches, found, strict=True):
        truthful = results[task_of(k, s, v, i, 1.0).key]
        best = results[task_of(k, s, v, i, br.multiplier).key]
        rel = br.regret / abs(br.truthful_utility) if br.truthful_utility else np.nan
        rows.append(
            {
                "run": k,
                "seed": s,
                "scenario": problems[k].name,
                "variant": v,
                "agent": i,
                "br_multiplier": br.multiplier,
                "u_best": br.utility,
                "u_truth": br.truthful_utility,
                "regret": br.regret,
                "regret_rel": rel,
                "pays": bool(rel > pay_tol),
                "evaluations": len(br.multipliers),
                "status_truth": truthful["status"],
                "status_best": best["status"],
            }
        )
    frame = pd.DataFrame(rows)
    frame["seed"] = frame["seed"].astype("Int64")
    return frame


def _br_class(multiplier: float, tol: float) -> str:
    x = float(np.log10(multiplier))
    if abs(x) <= tol:
        return BR_BINS[2][0]
    for label, low, high in BR_BINS:
        if low != high and low <= x < high:
            return label
    return BR_BINS[-1][0]


def summary_table(regret: pd.DataFrame, tol: float) -> pd.DataFrame:
    rows = []
    for variant, g in regret.groupby("variant", sort=True):
        br = g["br_multiplier"].to_numpy(float)
        rows.append(
            {
                "variant": variant,
                "agent_scenarios": len(g),
                "mean_regret": g["regret"].mean(),
                "max_regret": g["regret"].max(),
                "mean_regret_rel": g["regret_rel"].mean(),
                "max_regret_rel": g["regret_rel"].max(),
                "share_pays": g["pays"].mean(),
                "br_median": float(np.median(br)),
                "br_min": float(br.min()),
                "br_max": float(br.max()),
                "share_br_truthful": float(np.mean(np.abs(np.log10(br)) <= tol)),
            }
        )
    return pd.DataFrame(rows)


def distribution_table(regret: pd.DataFrame, tol: float) -> pd.DataFrame:
    classes = [label for label, _, _ in BR_BINS]
    counts = {v: {c: 0 for c in classes} for v in sorted(regret["variant"].unique())}
    for variant, lam in zip(regret["variant"], regret["br_multiplier"], strict=True):
        counts[variant][_br_class(lam, tol)] += 1
    return pd.DataFrame([{"variant": v, **c} for v, c in counts.items()])


def curve_table(searches, found) -> pd.DataFrame:
    rows = []
    for (k, _s, v, i), br in zip(searches, found, strict=True):
        scale = abs(br.truthful_utility) or 1.0
        for lam, u in zip(br.multipliers, br.utilities, strict=True):
            rows.append(
                {"run": k, "variant": v, "agent": i, "multiplier": float(lam), "utility": float(u),
                 "gain_rel": (float(u) - br.truthful_utility) / scale}
            )  # fmt: skip
    return pd.DataFrame(rows)
