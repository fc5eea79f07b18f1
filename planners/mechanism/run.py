"""``planners.run``: reports in, allocation, transfers, execution and safety check out."""

from __future__ import annotations

import time

import numpy as np

from planners.cache import MechanismCache, default_cache
from planners.errors import ValidationError
from planners.mechanism.allocation import allocate, costs_of, solve_in_corridors
from planners.mechanism.strategyproof import allocate_in_range, reference_range
from planners.mechanism.transfers import clarke_pivot_transfers, submit_leave_one_out
from planners.options import MechanismOptions, check_variant
from planners.outcome import Outcome
from planners.problem import COST_LIMIT, Problem, as_report_multipliers, cost_bound, reported_weights
from planners.results import Allocation, TrajectorySet
from planners.safety import SafetyReport, check_safety
from planners.status import Status
from planners.variants import VARIANT_SPECS


def run(
    problem: Problem,
    multipliers,
    variant: str = "P4",
    *,
    cache: MechanismCache | None = None,
    **options,
) -> Outcome:
    """Run the multistage VCG mechanism and the decentralized execution.

    Args:
        problem: the landing scenario (true types inside).
        multipliers (array-like): report multipliers, ``(N,)`` (agent ``i`` reports ``lambda_i theta_i``) or
            ``(N, 2)`` per-term ``(lambda_Q, lambda_R)``.
        variant: one of :data:`planners.VARIANTS`.
        cache: solver cache (built solvers are reused across runs); a process-wide one if None.
        **options (Any): fields of :class:`planners.MechanismOptions`.

    Returns:
        An :class:`Outcome`; a solver failure is its ``status``, never an exception.
    """
    if not isinstance(problem, Problem):
        raise ValidationError("problem", f"expected a planners.Problem, got {type(problem).__name__}")
    check_variant(variant)
    opts = MechanismOptions.from_mapping(options).for_variant(variant)
    lam = as_report_multipliers(multipliers, problem.n_agents)
    for i, agent in enumerate(problem.agents):
        bound = cost_bound(agent, problem.dynamics, problem.horizon) * float(lam[i].max())
        if not bound <= COST_LIMIT:
            raise ValidationError(
                "multipliers",
                f"agent {i}'s multiplier {float(lam[i].max()):g} makes its reported cost reach {bound:.3g} > "
                f"{COST_LIMIT:g} (double precision overflows at 1.8e308)",
            )
    cache = cache if cache is not None else default_cache()
    started = time.perf_counter()

    true_weights = [(a.Q, a.Qf, a.R) for a in problem.agents]
    reported = [reported_weights(a, lam[i]) for i, a in enumerate(problem.agents)]
    loo_futures = submit_leave_one_out(problem, reported, variant, opts)  # None unless they run elsewhere
    spec = VARIANT_SPECS[variant]
    allocation_started = time.perf_counter()
    if spec.in_range:  # the allocation over the scenario's reference range (planners.mechanism.strategyproof)
        allocation = allocate_in_range(problem, reported, reference_range(problem, opts, cache), opts, cache)
    else:
        allocation = allocate(problem, reported, variant, opts, cache)
    timings = {f"{k}_s": v for k, v in allocation.timings.items()}
    timings["allocation_s"] = time.perf_counter() - allocation_started
    n = problem.n_agents
    if not allocation.ok:
        for future in loo_futures or ():
            future.cancel()  # no transfers without an allocation (a running one finishes unused)
        return _failed_outcome(problem, variant, lam, allocation, timings, started, opts)

    if not spec.transfers:
        pivot, transfer, source = np.full(n, np.nan), np.zeros(n), ()
        calls, status, messages, records = allocation.central_calls, Status.OK, [], ()
    else:
        tr = clarke_pivot_transfers(problem, reported, allocation, variant, opts, cache, loo_futures)
        pivot, transfer, source = tr.pivot_cost, tr.transfer, tr.pivot_source
        calls, status, messages, records = (
            allocation.central_calls + tr.central_calls,
            tr.status,
            list(tr.messages),
            tr.records,
        )
        timings["pivot_s"] = tr.seconds
        # the slowest leave-one-out pipeline (its wall time where it ran): with a worker per
        # pipeline, the run's critical path is the longer of it and the allocation
        timings["pipeline_max_s"] = max(tr.pipeline_seconds, default=0.0)
        # their wall times summed: what the pipelines take in one process, wherever they ran
        timings["pipeline_total_s"] = float(sum(tr.pipeline_seconds))

    exec_started = time.perf_counter()
    if not spec.corridors:  # no corridor: agents fly the Stage-1 reference
        executed, exec_records = allocation.trajectories, []
    else:
        executed, _, exec_records = solve_in_corridors(
            "execution", problem, true_weights, allocation.halfspaces, allocation.mixing,
            allocation.trajectories, opts, cache,
        )  # fmt: skip
    timings["execution_s"] = time.perf_counter() - exec_started
    failed_exec = [a for a, r in enumerate(exec_records) if not r.success]
    if failed_exec:
        status = Status.EXECUTION_FAILED
        messages.append(f"execution QP failed for agent(s) {failed_exec}")
        executed = TrajectorySet(np.full_like(executed.states, np.nan), np.full_like(executed.controls, np.nan))

    safety = check_safety(problem, executed.states, executed.controls, continuous=opts.continuous_safety)
    if not safety.safe and status in (Status.OK, Status.PIVOT_FAILED):
        status = Status.UNSAFE
        messages.append("; ".join(safety.violations))
    true_cost = costs_of(problem, true_weights, executed)
    records = allocation.records + tuple(records) + tuple(exec_records)
    return _outcome(problem, variant, lam, allocation, executed, safety, true_cost, pivot, transfer, calls, status,
                    "; ".join(messages), timings, started, source, records)  # fmt: skip


def _failed_outcome(
    problem: Problem,
    variant: str,
    lam: np.ndarray,
    allocation: Allocation,
    timings: dict,
    started: float,
    opts: MechanismOptions,
) -> Outcome:
    """No allocation: NaN trajectories and numbers, ``safe = False``, the failure as status."""
    n, T = problem.n_agents, problem.horizon
    nan = np.full(n, np.nan)
    executed = TrajectorySet(np.full((n, T + 1, 4), np.nan), np.full((n, T, 2), np.nan))
    safety = check_safety(problem, executed.states, executed.controls, continuous=opts.continuous_safety)
    return _outcome(problem, variant, lam, allocation, executed, safety, nan, nan, nan, allocation.central_calls,
                    allocation.status, allocation.message, timings, started, (), allocation.records)  # fmt: skip


def _outcome(
    problem: Problem,
    variant: str,
    lam: np.ndarray,
    allocation: Allocation,
    executed: TrajectorySet,
    safety: SafetyReport,
    true_cost: np.ndarray,
    pivot: np.ndarray,
    transfer: np.ndarray,
    calls: int,
    status: Status,
    message: str,
    timings: dict,
    started: float,
    pivot_source: tuple = (),
    records: tuple = (),
) -> Outcome:
    """The one place an :class:`Outcome` is built (``utility`` and ``social_valuation`` follow from the costs)."""
    timings["total_s"] = time.perf_counter() - started
    return Outcome(
        problem=problem,
        variant=variant,
        multipliers=lam,
        states=executed.states,
        controls=executed.controls,
        true_cost=true_cost,
        reported_cost=allocation.reported_cost,
        pivot_cost=pivot,
        transfer=transfer,
        utility=-true_cost - transfer,
        social_valuation=float(-np.sum(true_cost)),
        central_calls=calls,
        status=status,
        message=message,
        timings=timings,
        pivot_source=tuple(pivot_source),
        safety=safety,
        allocation=allocation,
        solver_records=records,
    )
