"""``aam-vcg stream``: incentives when every allocation constrains the aircraft that come later.

For each variant the study runs the stream truthfully (:func:`planners.streams.run_stream`), then:

- **within a round**, per aircraft ``i`` of round ``r``: the probe's best-response search
  (:func:`aam_vcg_env.studies.search.search_best_response`) on ``i``'s report, the others of the
  round truthful and the commitments fixed (each evaluation is the round's problem, moving obstacles
  included, run as a plain study task), giving ``lambda_i^BR`` and the gain
  ``u_i(lambda^BR) - u_i(1)`` (absolute and relative to ``|u_i(1)|``; it *pays* above ``pay_tol``);
- **across rounds**, per aircraft ``i``: the stream again with ``i`` reporting ``lambda_i^BR`` and,
  separately, the fixed ``misreport`` (default x100), the others truthful. Rounds up to ``i``'s are
  unchanged (nobody in them reports later), so the difference is in the later rounds: the
  *externality* ``E_i = sum_{j later} J_j(lie) - sum_{j later} J_j(truth)`` over the aircraft ``j``
  not allocated by ``i``'s round, which the round-by-round transfers do not charge (positive: the
  lie makes later aircraft pay more in cost). It is ``NaN`` when a later aircraft is allocated in
  one run and not in the other;
- **the price of rounds**: the stream's social cost ``sum_i J_i`` against the batch mechanism
  (:func:`planners.run`) on the same aircraft as one problem, where ``N <= batch_limit``: every
  aircraft entering at once with its own flight time, the clairvoyant planner that waits for all of
  them. The difference is what committing in rounds costs (negative: the rounds did better, e.g.
  because entering in turn keeps the tunnel less crowded than entering together).

Every run is a task of the store (a round task is a :class:`~aam_vcg_env.studies.tasks.Task` with the
round's problem embedded; a stream is a :class:`StreamTask`), so an interrupted study resumes.
Tables: ``stream_summary`` (per variant: social cost, the batch's, ``price_rel`` = (stream - batch) /
batch, the largest within-round ``gain_rel``, the share of aircraft whose misreport pays, the mean
externality relative to the later aircraft's truthful cost at the best response and at the fixed
misreport, and the largest absolute one), ``stream_aircraft`` (per variant and aircraft),
``stream_rounds`` (per variant and round); with figures, ``stream.png`` (three rounds of the
first variant, new corridors in colour, committed grey) and ``stream.gif`` (the whole stream).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pandas as pd

import planners
from aam_vcg_env.studies.common import Study, StudyResult, StudySettings
from aam_vcg_env.studies.executors import default_workers
from aam_vcg_env.studies.outputs import console_table, save_summary, write_table
from aam_vcg_env.studies.search import check_search_settings, search_best_response
from aam_vcg_env.studies.stream_task import NUMBERS, StreamTask, build_stream, stream_spec
from aam_vcg_env.studies.tasks import ERROR_STATUS, Task
from planners.options import check_variant
from planners.streams import RoundRule, Stream

_USABLE = ("ok", "pivot_failed")


# -- the study ---------------------------------------------------------------------------------------------
def _usable_utility(result: Mapping[str, Any], agent: int) -> float | None:
    u = result["utility"][agent]
    return float(u) if result["status"] in _USABLE and u is not None and np.isfinite(u) else None


def externality(truth: Mapping[str, Any], lie: Mapping[str, Any], aircraft: int) -> tuple[float, int]:
    """``(E_i, later aircraft)``: the change of the later aircraft's true costs (module docstring)."""
    mine = truth["round_of"][aircraft]
    later = [j for j, r in enumerate(truth["round_of"]) if j != aircraft and (r > mine or r < 0)]
    if not later:
        return 0.0, 0
    before, after = (np.array([d["true_cost"][j] for j in later], dtype=float) for d in (truth, lie))
    if np.any(np.isnan(before) != np.isnan(after)):
        return math.nan, len(later)
    return float(np.nansum(after) - np.nansum(before)), len(later)


def batch_problem(stream: Stream) -> tuple[planners.Problem | None, str]:
    """The stream's aircraft as one batch problem (each with its flight time), or None and why not."""
    specs = [stream.agent(i) for i in range(stream.n_aircraft)]
    try:
        return stream.airspace(specs, name=f"{stream.name}-batch"), ""
    except planners.ValidationError as exc:
        return None, str(exc)


def run_stream_study(
    settings: StudySettings,
    stream: str = "paper-stream",
    stream_options: Mapping[str, Any] | None = None,
    variants: Sequence[str] = ("P4", "P6"),
    rule: Mapping[str, Any] | None = None,
    misreport: float = 100.0,
    multiplier_range: Sequence[float] = (0.01, 100.0),
    grid_size: int = 9,
    refine: bool = True,
    refine_tol: float = 0.02,
    max_refine_evals: int = 12,
    failure_utility: float = -10.0,
    pay_tol: float = 1e-6,
    batch_limit: int = 10,
) -> StudyResult:
    """Run (or resume) the stream study (module docstring); tables ``summary``, ``aircraft``, ``rounds``."""
    variants = [check_variant(v, "variants") for v in variants]
    lo, hi = check_search_settings(multiplier_range, grid_size, refine_tol, max_refine_evals, pay_tol)
    if batch_limit < 0:
        raise planners.ValidationError("batch_limit", f"must be >= 0 (0: no batch), got {batch_limit}")
    if not (np.isfinite(misreport) and misreport > 0):
        raise planners.ValidationError("misreport", f"must be a positive number, got {misreport!r}")
    spec = stream_spec(stream, **dict(stream_options or {}))
    the_stream = build_stream(spec)
    rule = dict(rule or {"period": 4.0, "max_agents": 4})
    RoundRule(**rule)
    n = the_stream.n_aircraft
    parameters = {
        "stream": spec, "aircraft": n, "variants": variants, "rule": rule, "misreport": misreport,
        "range": [lo, hi], "grid": grid_size, "refine": refine, "refine_tol": refine_tol,
        "max_refine_evals": max_refine_evals, "failure_utility": failure_utility, "pay_tol": pay_tol,
        "batch_limit": batch_limit, "options": settings.options,
    }  # fmt: skip
    with Study("stream", settings, parameters) as study:
        truthful = {v: StreamTask.make(spec, v, rule, [1.0] * n, settings.options) for v in variants}
        stored = study.runner.run_batch(list(truthful.values()), "stream truthful")
        truth = {v: stored[t.key] for v, t in truthful.items()}
        for v in variants:
            if truth[v]["status"] == ERROR_STATUS:
                raise RuntimeError(f"the truthful {v} stream raised: {truth[v]['message']}")

        # within each round: the best response of each aircraft, the others truthful, commitments fixed
        searches = [(v, r, a) for v in variants for r in truth[v]["rounds"] if r["problem"] for a in r["aircraft"]]

        def task_of(v: str, r: Mapping, aircraft: int, lam: float) -> Task:
            reports = [float(lam) if a == aircraft else 1.0 for a in r["aircraft"]]
            scenario = {"name": f"{spec['name']}-round-{r['index']}", "problem": r["problem"]}
            return Task.make(scenario, v, reports, settings.options)

        grid = sorted({10.0 ** float(g) for g in np.linspace(np.log10(lo), np.log10(hi), grid_size)} | {1.0})
        study.runner.run_batch([task_of(v, r, a, lam) for v, r, a in searches for lam in grid], "round grid")
        found = _searches(
            study, searches, task_of, (lo, hi), grid_size, refine, refine_tol, max_refine_evals, failure_utility
        )

        # across rounds: the stream again with each aircraft's best response and with the fixed misreport
        def lie_task(v: str, aircraft: int, lam: float) -> StreamTask:
            reports = [1.0] * n
            reports[aircraft] = float(lam)
            return StreamTask.make(spec, v, rule, reports, settings.options)

        lies = {(v, a, kind): lie_task(v, a, lam) for (v, _r, a), br in zip(searches, found, strict=True)
                for kind, lam in (("br", br.multiplier), ("fixed", misreport)) if lam != 1.0}  # fmt: skip
        stored.update(study.runner.run_batch(list(lies.values()), "stream misreports"))

        batch, why_not = batch_problem(the_stream) if n <= batch_limit else (None, f"N = {n} > {batch_limit}")
        why_not = why_not.split(":")[0] + " invalid" if why_not and n <= batch_limit else why_not
        batch_tasks = {}
        if batch is not None:
            scenario = {"name": batch.name, "problem": planners.problem_to_dict(batch)}
            batch_tasks = {v: Task.make(scenario, v, [1.0] * n, settings.options) for v in variants}
            stored.update(study.runner.run_batch(list(batch_tasks.values()), "batch"))

        aircraft_rows = []
        for (v, r, a), br in zip(searches, found, strict=True):
            row = {"variant": v, "aircraft": a, "round": r["index"], "round_time": r["time"],
                   "committed": len(r["committed"]), **{k: truth[v][k][a] for k in NUMBERS}}  # fmt: skip
            rel = br.regret / abs(br.truthful_utility) if br.truthful_utility else math.nan
            row.update(br_multiplier=br.multiplier, u_best=br.utility, u_truth=br.truthful_utility,
                       gain=br.regret, gain_rel=rel, pays=bool(rel > pay_tol))  # fmt: skip
            for kind in ("br", "fixed"):
                task = lies.get((v, a, kind))
                ext, later = (0.0, None) if task is None else externality(truth[v], stored[task.key], a)
                if later is None:
                    later = sum(1 for j, q in enumerate(truth[v]["round_of"]) if j != a and (q > r["index"] or q < 0))
                row[f"externality_{kind}"] = ext
                base = sum(truth[v]["true_cost"][j] for j, q in enumerate(truth[v]["round_of"]) if q > r["index"])
                row[f"externality_{kind}_rel"] = ext / base if base else (0.0 if ext == 0 else math.nan)
                row["later_aircraft"] = later
            aircraft_rows.append(row)
        aircraft = pd.DataFrame(aircraft_rows)
        rounds = pd.DataFrame(
            [{"variant": v, **{k: r[k] for k in ("index", "time", "status", "social_cost", "seconds")},
              "aircraft": " ".join(map(str, r["aircraft"])), "committed": len(r["committed"]), "held": len(r["held"])}
             for v in variants for r in truth[v]["rounds"]]
        )  # fmt: skip
        summary = _summary(variants, truth, aircraft, batch_tasks, stored, why_not)
        study.add_data(write_table(aircraft, study.out / "stream_aircraft.parquet", csv=settings.csv))
        study.add_data(write_table(rounds, study.out / "stream_rounds.parquet", csv=settings.csv))
        what = f"{spec['name']} ({n} aircraft), rounds {rule}"
        titles = {
            "stream_summary": f"Stream study per variant: {what}",
            "stream_aircraft": f"Per aircraft: within-round best response and cross-round externality ({what})",
            "stream_rounds": f"Per round, truthful ({what})",
        }
        note = (
            f"gain = u_i(lambda_BR) - u_i(1) within the aircraft's round (others truthful, commitments fixed; pays "
            f"above {pay_tol:g} relative); externality = change of the later aircraft's true costs when the aircraft "
            f"reports lambda_BR (br) or x{misreport:g} (fixed); price of rounds = stream - batch social cost."
        )
        formats = {"social_cost": ",.6g", "batch_cost": ",.6g", "price_rel": ".3g", "max_gain_rel": ".3g",
                   "share_pays": ".2f", "ext_br_mean_rel": ".3g", "ext_fixed_mean_rel": ".3g",
                   "ext_fixed_max_abs_rel": ".3g"}  # fmt: skip
        aircraft_formats = {c: ".4g" for c in aircraft.columns if aircraft[c].dtype.kind == "f"}
        study.add_table(save_summary(summary, study.out, "stream_summary", titles["stream_summary"], formats, note))
        study.add_table(
            save_summary(aircraft, study.out, "stream_aircraft", titles["stream_aircraft"], aircraft_formats)
        )
        study.add_table(
            save_summary(rounds, study.out, "stream_rounds", titles["stream_rounds"], {"social_cost": ",.6g"})
        )
        if not settings.quiet:
            print(console_table(summary, titles["stream_summary"], formats))
            shown = ["variant", "aircraft", "round", "committed", "utility", "transfer", "br_multiplier", "gain_rel",
                     "externality_br_rel", "externality_fixed_rel"]  # fmt: skip
            print(console_table(aircraft[shown], titles["stream_aircraft"], aircraft_formats))
        if settings.figures:
            _figures(study, truthful[variants[0]], spec)
        manifest = study.finish(len(stored) + sum(len(b.multipliers) for b in found))
        study.log(
            f"{study.runner.computed} tasks computed, {study.runner.cached} from the store; results in {study.out}"
        )
        return study.result({"summary": summary, "aircraft": aircraft, "rounds": rounds}, manifest)


def _searches(study, searches, task_of, bounds, grid_size, refine, refine_tol, max_refine_evals, failure_utility):
    """Each aircraft's best-response search over its round (threads sharing the executor)."""
    lock, progress = threading.Lock(), study.runner.progress

    def search(v, r, aircraft):
        index = r["aircraft"].index(aircraft)
        scale = max(
            1.0, abs(float(np.nan_to_num(study.runner.evaluate(task_of(v, r, aircraft, 1.0))["utility"][index])))
        )

        def utility_of(lam: float) -> float:
            u = _usable_utility(study.runner.evaluate(task_of(v, r, aircraft, lam), advance=False), index)
            with lock:
                progress.advance()
            return u if u is not None else failure_utility * scale

        return search_best_response(
            utility_of, bounds, grid_size, refine=refine, refine_tol=refine_tol, max_refine_evals=max_refine_evals,
            agent=aircraft,
        )  # fmt: skip

    progress.start("round best responses", total=len(searches) * (grid_size + max_refine_evals + 1), completed=0)
    try:
        threads = max(1, min(len(searches), 2 * (study.settings.workers or default_workers())))
        with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="stream") as pool:
            return list(pool.map(lambda args: search(*args), searches))
    finally:
        progress.stop()


def _summary(variants, truth, aircraft: pd.DataFrame, batch_tasks, stored, why_not: str) -> pd.DataFrame:
    rows = []
    for v in variants:
        t, g = truth[v], aircraft[aircraft["variant"] == v]
        batch = stored.get(batch_tasks[v].key) if v in batch_tasks else None
        batch_cost = math.nan
        if batch is not None and batch["status"] in _USABLE:
            batch_cost = float(np.sum(batch["true_cost"]))
        price = t["social_cost"] - batch_cost
        rows.append(
            {
                "variant": v, "status": t["status"], "aircraft": len(t["round_of"]),
                "rounds": sum(1 for r in t["rounds"] if r["problem"]), "social_cost": t["social_cost"],
                "batch_cost": batch_cost, "batch_status": batch["status"] if batch is not None else why_not,
                "price_rel": price / batch_cost if batch_cost else math.nan,
                "max_gain_rel": g["gain_rel"].max(), "share_pays": g["pays"].mean(),
                "ext_br_mean_rel": g["externality_br_rel"].mean(),
                "ext_fixed_mean_rel": g["externality_fixed_rel"].mean(),
                "ext_fixed_max_abs_rel": g["externality_fixed_rel"].abs().max(),
            }
        )  # fmt: skip
    return pd.DataFrame(rows)


def _figures(study: Study, task: StreamTask, spec: Mapping[str, Any]) -> None:
    """``stream.png`` and ``stream.gif`` of the first variant's truthful stream (run again in this
    process only when they are missing)."""
    from aam_vcg_env.rendering.stream import save_stream_animation, save_stream_figure

    png, gif = study.out / "stream.png", study.out / "stream.gif"
    if not (png.is_file() and gif.is_file()):
        study.log(f"figures of the truthful {task.variant} stream")
        outcome = task.run()
        save_stream_figure(outcome, png)
        save_stream_animation(outcome, gif, stride=3)
    study.add_figure(png, f"Three rounds of {spec['name']} ({task.variant}): new corridors in colour, committed grey")
    study.add_figure(gif, f"The whole truthful stream ({task.variant})")
