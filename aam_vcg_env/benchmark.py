"""Timing harness of ``aam-vcg bench``: the full mechanism (P4 by default) per agent count, stage
by stage, next to a straightforward Stage-1 baseline (CasADi ``Opti`` rebuilt per call, cold start).

For each ``N`` the scenario is ``paper-nominal`` (N = 3) or ``paper-scaling(N)``, agent N
misreports x100 as in the paper's nominal case, and for each variant asked for:

- ``mechanism_s``: ``planners.run`` of the variant with transfers (for P4 all ``N^2 + 2N + 2``
  central calls and the execution), median over ``repeats`` runs with built solvers (the one-off
  build time is ``build_s``; for P6 it includes building the reference range, so ``mechanism_s``
  is P6's time per step after the first step of a scenario); with ``repeats = 0`` the first run
  is the one timed, builds included, and ``build_s`` is ``nan`` (for large ``N``, where a second
  run of the mechanism is too long); ``p4_ratio``: ``mechanism_s`` over the P4 row's of the same
  ``N`` when P4 is benched too;
- ``stage1_s`` / ``stage2_s`` / ``final_s`` / ``pivot_s`` / ``execution_s``: medians of the
  per-stage wall times of those runs;
- ``critical_path_s``: the wall time of the run with a worker per pipeline (``N + 1`` workers, e.g.
  ``pipelines="ray"`` on a cluster): ``max(allocation_s, pipeline_max_s) + dispatch_s +
  execution_s``, from the timed runs' own timings: ``allocation_s`` the allocation's wall time,
  ``pipeline_max_s`` the slowest leave-one-out pipeline's (each timed where it ran), ``dispatch_s``
  the measured round trip of one pipeline's arguments and result through a warm spawned worker
  (0 for P1 and P6, whose pivots stay in the calling process);
- ``pipeline_total_s``: the leave-one-out pipelines' own wall times summed, and ``one_process_s``
  ``allocation_s + pipeline_total_s + execution_s``: what the run takes in one process, also when
  the bench ran with ``workers > 1`` (there ``mechanism_s`` is the wall time with those workers);
- ``agent_qp_s``: median of one agent-level execution QP;
- ``stage1_iterations``: median SCP (or IPOPT) iterations over every Stage-1 solve of those runs
  (the allocation's and the leave-one-out ones); ``fallbacks``: IPOPT fallbacks (of the SCP Stage
  1 and of every corridor and joint QP) plus elastic QPs over all timed runs (``ipopt_fallbacks``
  and ``elastic_qps`` separately); ``qp_retries``: corridor QPs that PIQP solved only on a retry
  (``planners.solvers.settings.CORRIDOR_QP_CHAIN``: the tight tolerance at the higher regularization
  floor, the usual tolerance, the higher floor or the condensed KKT);
  ``peak_rss_mb``: the peak resident memory of the process (and of its worker processes) after
  the timed runs, before the baseline;
- ``baseline_stage1_s``: the Opti baseline of the same Stage 1 (``planners.baselines.opti_stage1``), and
  ``stage1_objective_gap``: ``(J_fast - J_baseline) / |J_baseline|`` (negative: fast is better);
  both compare like with like: the baseline has no inter-sample rows, so they use a Stage 1 of the
  fast solver with the paper's sampled-only rows (``stage1_sampled_s``, one solve), while
  ``stage1_s`` is the mechanism's own (with inter-sample safety, the default); not
  for P6, which runs no Stage 1 on the reports.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import multiprocessing
import os
import platform
import re
import resource
import statistics
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np

import planners
from aam_vcg_env import scenarios
from aam_vcg_env.studies.common import code_state
from planners.baselines.opti_stage1 import solve_stage1_opti
from planners.problem import as_report_multipliers, reported_weights
from planners.solvers.settings import PIQP_RETRIES
from planners.stage1.solve import solve_stage1

#: the paper's Table I (central time, agent-level time, seconds) by agent count
PAPER_TABLE_I = {3: (147.08, 2.26), 4: (347.4, 2.30), 5: (924.0, 2.34)}


@dataclass(frozen=True)
class BenchRow:
    variant: str
    n_agents: int
    mechanism_s: float
    stage1_s: float
    stage2_s: float
    final_s: float
    pivot_s: float
    execution_s: float
    allocation_s: float
    pipeline_max_s: float
    pipeline_total_s: float
    one_process_s: float
    dispatch_s: float
    critical_path_s: float
    agent_qp_s: float
    baseline_stage1_s: float
    stage1_sampled_s: float
    stage1_objective_gap: float
    build_s: float
    stage1_iterations: float
    fallbacks: int
    ipopt_fallbacks: int
    elastic_qps: int
    qp_retries: int
    peak_rss_mb: float
    central_calls: int
    status: str
    paper_central_s: float | None
    paper_agent_s: float | None

    @property
    def baseline_ratio(self) -> float:
        """``baseline_stage1_s / stage1_sampled_s``: how much faster the fast Stage 1 is on the
        baseline's (sampled-only) problem."""
        return self.baseline_stage1_s / self.stage1_sampled_s


def bench_problem(n_agents: int) -> planners.Problem:
    return scenarios.get("paper-nominal") if n_agents == 3 else scenarios.paper_scaling(n_agents)


def bench_multipliers(n_agents: int) -> list[float]:
    return [1.0] * (n_agents - 1) + [scenarios.NOMINAL_MISREPORT]


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values)) if values else float("nan")


def peak_rss_mb() -> float:
    """Peak resident memory (MiB) of this process and of its finished children (Linux: KiB)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, children) / 1024


#: how a record solved by one of PIQP's retries begins (``piqp_floor after ...``)
_RETRY_PREFIXES = tuple(f"{profile} after" for profile in PIQP_RETRIES)


def solve_counts(records) -> tuple[float, int, int, int]:
    """``(median Stage-1 iterations, IPOPT fallbacks, elastic QPs, PIQP retries)`` of ``records``:
    the fallbacks of Stage 1 (``ipopt after scp``) and of the QPs (``ipopt after piqp...``), the
    QPs solved by a PIQP retry (``piqp_floor after piqp``, ``piqp_condensed after ...``)."""
    stage1 = [r for r in records if r.stage == "stage1"]
    fallbacks = sum(r.return_status.startswith("ipopt after") for r in records)
    elastic = sum(int(m) for r in stage1 for m in re.findall(r"(\d+) elastic QPs", r.return_status))
    retries = sum(r.return_status.startswith(_RETRY_PREFIXES) for r in records)
    return _median([r.iterations for r in stage1]), fallbacks, elastic, retries


def bench_agents(
    n_agents: int, repeats: int = 3, baseline: bool = True, options: dict | None = None, variant: str = "P4"
) -> BenchRow:
    """Time ``variant``'s mechanism for ``n_agents`` (see the module docstring)."""
    options = dict(options or {})
    problem, lam = bench_problem(n_agents), bench_multipliers(n_agents)
    cache = planners.MechanismCache()
    first = planners.run(problem, lam, variant, cache=cache, **options)  # builds every solver (and P6's range)
    # repeats = 0: the first run is the timed one (builds included)
    outcomes = [planners.run(problem, lam, variant, cache=cache, **options) for _ in range(repeats)] or [first]
    timings = {key: _median([o.timings.get(key, np.nan) for o in outcomes]) for key in outcomes[0].timings}
    qp_seconds = [r.seconds for o in outcomes for r in o.solver_records if r.stage == "execution"]
    counts = solve_counts([r for o in outcomes for r in o.solver_records])
    iterations, ipopt_fallbacks, elastic_qps, qp_retries = counts
    peak = peak_rss_mb()
    allocation_s = timings.get("allocation_s", np.nan)
    pipeline_max_s = timings.get("pipeline_max_s", 0.0)
    pipeline_total_s = timings.get("pipeline_total_s", 0.0)
    execution_s = timings.get("execution_s", np.nan)
    # a transfer-free variant (P1) and P6 (pivots on the range in this process) dispatch nothing
    dispatches = planners.VARIANT_SPECS[variant].transfers and not planners.VARIANT_SPECS[variant].in_range
    dispatch_s = dispatch_overhead_s(outcomes[0], problem, lam, variant) if dispatches else 0.0

    weights = [
        reported_weights(a, m) for a, m in zip(problem.agents, as_report_multipliers(lam, n_agents), strict=True)
    ]
    # the baseline's problem: the paper's sampled-only rows
    sampled = planners.MechanismOptions(
        stage1_solver=options.get("stage1_solver", planners.MechanismOptions().stage1_solver), inter_sample_safety=False
    )
    baseline_s, sampled_s, gap = float("nan"), float("nan"), float("nan")
    if baseline and variant != "P6":
        # the first solve builds that solver, the second is timed (as the mechanism runs are, with built solvers)
        solve_stage1(problem, weights, sampled, cache)
        stage1 = solve_stage1(problem, weights, sampled, cache)
        sampled_s = stage1.record.seconds
        reference = solve_stage1_opti(problem, weights)
        baseline_s = reference.record.seconds
        if reference.record.success:
            gap = (stage1.objective - reference.objective) / abs(reference.objective)
    paper = PAPER_TABLE_I.get(n_agents, (None, None))
    return BenchRow(
        variant=variant,
        n_agents=n_agents,
        mechanism_s=timings["total_s"],
        stage1_s=timings.get("stage1_s", np.nan),
        stage2_s=timings.get("stage2_s", np.nan),
        final_s=timings.get("final_s", np.nan),
        pivot_s=timings.get("pivot_s", np.nan),
        execution_s=execution_s,
        allocation_s=allocation_s,
        pipeline_max_s=pipeline_max_s,
        pipeline_total_s=pipeline_total_s,
        one_process_s=allocation_s + pipeline_total_s + execution_s,
        dispatch_s=dispatch_s,
        critical_path_s=max(allocation_s, pipeline_max_s) + dispatch_s + execution_s,
        agent_qp_s=_median(qp_seconds),
        baseline_stage1_s=baseline_s,
        stage1_sampled_s=sampled_s,
        stage1_objective_gap=float(gap),
        build_s=max(first.timings["total_s"] - timings["total_s"], 0.0) if repeats else float("nan"),
        stage1_iterations=iterations,
        fallbacks=ipopt_fallbacks + elastic_qps,
        ipopt_fallbacks=ipopt_fallbacks,
        elastic_qps=elastic_qps,
        qp_retries=qp_retries,
        peak_rss_mb=peak,
        central_calls=int(outcomes[0].central_calls),
        status=outcomes[0].status.value,
        paper_central_s=paper[0],
        paper_agent_s=paper[1],
    )


def _echo(payload):
    return payload


def dispatch_overhead_s(outcome: planners.Outcome, problem, lam, variant: str, repeats: int = 3) -> float:
    """The round trip of one leave-one-out pipeline through a warm spawned worker, without the work:
    its arguments there and a result of an allocation's size back (median of ``repeats``)."""
    payload = (problem, lam, 0, variant, planners.MechanismOptions(), outcome.allocation)
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        pool.submit(_echo, None).result()  # start the worker
        times = []
        for _ in range(repeats):
            started = time.perf_counter()
            pool.submit(_echo, payload).result()
            times.append(time.perf_counter() - started)
    return _median(times)


def machine_info() -> dict:
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "casadi": __import__("casadi").__version__,
    }


def run_benchmark(
    agents: Sequence[int] = (3, 5),
    repeats: int = 3,
    baseline: bool = True,
    options: dict | None = None,
    progress: Callable[[str], None] | None = None,
    variants: Sequence[str] = ("P4",),
) -> dict:
    """The benchmark report: ``{"rows": [...], "machine", "date", "repetitions", "options", "variants"}``,
    one row per agent count and variant."""
    rows, code = [], code_state()
    for n in agents:
        for variant in variants:
            if progress is not None:
                progress(f"N = {n}, {variant}")
            rows.append(bench_agents(n, repeats, baseline, options, variant))
    p4 = {r.n_agents: r.mechanism_s for r in rows if r.variant == "P4"}
    return {
        "rows": [
            dict(asdict(r), baseline_ratio=r.baseline_ratio, p4_ratio=r.mechanism_s / p4.get(r.n_agents, np.nan))
            for r in rows
        ],
        "variants": list(variants),
        "code": code,  # the checkout timed: its path, commit and whether it had local changes
        "machine": machine_info(),
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "repetitions": repeats,
        "options": dict(options or {}),
        "paper_table_I": {str(n): {"central_s": c, "agent_s": a} for n, (c, a) in PAPER_TABLE_I.items()},
    }


def report_json(report: dict) -> str:
    """``report`` as strict JSON: non-finite numbers (a skipped baseline's ``nan``) become ``null``."""

    def finite(value):
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {key: finite(item) for key, item in value.items()}
        if isinstance(value, list | tuple):
            return [finite(item) for item in value]
        return value

    return json.dumps(finite(report), indent=2, allow_nan=False) + "\n"
