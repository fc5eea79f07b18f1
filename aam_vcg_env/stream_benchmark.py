"""Timing harness of ``aam-vcg stream-bench``: whole streams of ``paper-stream`` per length and variant,
in one process, next to the Opti baseline's Stage 1 of ``paper-nominal`` (N = 3) timed in the same run.

For each stream length ``N`` (default 25, 50, 100; the same seed, so the shorter streams are the first
aircraft of the longer ones) and each variant (default P4, P6), the stream is allocated truthfully in
rounds (default every 4 s, at most 4 aircraft a round) with a fresh solver cache, so each stream pays
its own solver builds as a user's first run does. A row has the wall time ``seconds`` and
``per_aircraft_s``, the rounds and the largest round's time, the committed aircraft a round kept
clear of (largest and mean), holds and rejections, Stage-1 IPOPT fallbacks, the built solvers, the
status and the stream check's verdict; ``growth`` is ``per_aircraft_s`` over the shortest stream's of
the same variant (the target: at most 1.5 from 25 to 100 aircraft).

``baseline_stage1_s`` (the report's, not a row's): CasADi ``Opti`` rebuilt and solved cold on the
nominal case's Stage 1 with truthful weights (:mod:`planners.baselines.opti_stage1`), timed before the
streams; it is the number ``aam-vcg bench`` reports beside its rows, to rescale times between machines
and days.
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

import planners
from aam_vcg_env.benchmark import machine_info, peak_rss_mb
from aam_vcg_env.studies.common import code_state
from planners import scenarios
from planners.baselines.opti_stage1 import solve_stage1_opti
from planners.streams import RoundRule, run_stream


@dataclass(frozen=True)
class StreamBenchRow:
    variant: str
    n_aircraft: int
    seconds: float
    per_aircraft_s: float
    rounds: int
    max_round_s: float
    max_round_agents: int
    max_committed: int
    mean_committed: float
    holds: int
    rejected: int
    stage1_fallbacks: int
    solvers_built: int
    social_cost: float
    status: str
    safe: bool
    min_separation_continuous: float
    peak_rss_mb: float


def bench_stream(
    n_aircraft: int, variant: str, rule: RoundRule, rate: float, seed: int, options: dict
) -> StreamBenchRow:
    """One stream of ``n_aircraft`` under ``variant`` (module docstring)."""
    stream = scenarios.get_stream("paper-stream", n_aircraft=n_aircraft, rate=rate, seed=seed)
    cache = planners.MechanismCache()
    started = time.perf_counter()
    outcome = run_stream(stream, variant, None, rule, cache=cache, **options)
    seconds = time.perf_counter() - started
    allocated = [r for r in outcome.rounds if r.outcome is not None]
    committed = [len(r.plan.committed) for r in allocated]
    records = [rec for r in allocated for rec in r.outcome.solver_records if rec.stage == "stage1"]
    return StreamBenchRow(
        variant=variant,
        n_aircraft=n_aircraft,
        seconds=seconds,
        per_aircraft_s=seconds / n_aircraft,
        rounds=len(allocated),
        max_round_s=float(outcome.timings["max_round_s"]),
        max_round_agents=max(len(r.plan.aircraft) for r in allocated),
        max_committed=max(committed),
        mean_committed=float(np.mean(committed)),
        holds=sum(len(r.plan.held) for r in outcome.rounds),
        rejected=len(outcome.rejected),
        stage1_fallbacks=sum(rec.return_status.startswith("ipopt after") for rec in records),
        solvers_built=len(cache),
        social_cost=outcome.social_cost,
        status=outcome.status.value,
        safe=bool(outcome.safety.safe),
        min_separation_continuous=float(outcome.safety.min_separation_continuous),
        peak_rss_mb=peak_rss_mb(),
    )


def baseline_seconds() -> float:
    """The Opti baseline's Stage 1 of ``paper-nominal`` with truthful weights (seconds)."""
    problem = scenarios.get("paper-nominal")
    weights = [(a.Q, a.Qf, a.R) for a in problem.agents]
    return float(solve_stage1_opti(problem, weights).record.seconds)


def run_stream_benchmark(
    lengths: Sequence[int] = (25, 50, 100),
    variants: Sequence[str] = ("P4", "P6"),
    rule: RoundRule | None = None,
    rate: float = 0.5,
    seed: int = 0,
    options: dict | None = None,
    baseline: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """The report: ``{"rows", "baseline_stage1_s", "rule", "rate", "seed", "code", "machine", "date", ...}``."""
    rule = rule if rule is not None else RoundRule(period=4.0, max_agents=4)
    options = dict(options or {})
    code = code_state()
    base = baseline_seconds() if baseline else float("nan")
    if progress is not None and baseline:
        progress(f"Opti baseline (paper-nominal Stage 1): {base:.1f} s")
    rows = []
    for variant in variants:
        for n in lengths:
            if progress is not None:
                progress(f"{n} aircraft, {variant}")
            rows.append(bench_stream(n, variant, rule, rate, seed, options))
            if progress is not None:
                progress(
                    f"{n} aircraft, {variant}: {rows[-1].seconds:.1f} s ({rows[-1].per_aircraft_s:.2f} s per aircraft)"
                )
    shortest = {}
    for row in rows:
        shortest.setdefault(row.variant, row.per_aircraft_s)
    return {
        "rows": [dict(asdict(r), growth=r.per_aircraft_s / shortest[r.variant]) for r in rows],
        "baseline_stage1_s": base,
        "stream": "paper-stream",
        "rate": rate,
        "seed": seed,
        "rule": rule.to_dict(),
        "options": options,
        "code": code,
        "machine": machine_info(),
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
    }


def stream_bench_table(report: dict) -> str:
    """The rows as a Markdown table (the README's)."""
    lines = [
        "| variant | aircraft | rounds | time | per aircraft | growth | largest round | committed (max) | holds "
        "| status |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for r in report["rows"]:
        lines.append(
            f"| {r['variant']} | {r['n_aircraft']} | {r['rounds']} | {r['seconds']:.0f} s "
            f"| {r['per_aircraft_s']:.2f} s | {r['growth']:.2f}x | {r['max_round_s']:.1f} s "
            f"| {r['max_committed']} | {r['holds']} "
            f"| {r['status']}{'' if r['safe'] else ' (unsafe)'} |"
        )
    return "\n".join(lines)
