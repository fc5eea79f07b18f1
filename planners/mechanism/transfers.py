"""Stage 3: Clarke-pivot transfers with leave-one-out re-runs of the allocation pipeline.

    t_i = sum_{j != i} J_j(y*, theta~_j) - sum_{j != i} J_j(y*_{-i}, theta~_j)

``y*_{-i}`` is the same pipeline re-run without agent ``i`` (same horizon and airspace); the
second sum is the *pivot cost*. ``t_i > 0`` is a charge, ``t_i < 0`` a credit. Because the
pipeline is a local solver, ``y*_{-i}`` can be worse than ``y*`` restricted to the others (a
feasible candidate), giving ``t_i < 0``; ``pivot="best"`` takes the lower of the two.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from planners.cache import MechanismCache, default_cache
from planners.mechanism.allocation import allocate, merged
from planners.mechanism.pools import submit
from planners.mechanism.strategyproof import allocate_in_range, reference_range
from planners.options import MechanismOptions
from planners.problem import Problem, Weights
from planners.results import Allocation, Transfers
from planners.stage1.passing_orders import candidate_orders, induced_orders, retry_orders
from planners.stage1.reference_starts import reference_start
from planners.status import Status
from planners.variants import VARIANT_SPECS

#: where agent i's pivot cost came from
PIVOT_SOURCES = ("pipeline", "allocation", "fallback")


def leave_one_out(
    problem: Problem,
    weights: Weights,
    agent: int,
    variant: str,
    options: MechanismOptions,
    cache: MechanismCache | None = None,
    allocation: Allocation | None = None,
) -> Allocation:
    """``y*_{-i}``: ``variant``'s pipeline re-run without ``agent`` (same horizon and airspace).

    With ``options.loo_guess == "allocation"`` Stage 1 starts from ``allocation`` without the agent.
    Otherwise it searches the orders the full problem's candidates induce on the others
    (:func:`planners.stage1.passing_orders.induced_orders`); if every one fails, it tries
    :data:`planners.stage1.passing_orders.RETRY_ORDERS` further nearest orders before giving up. Each
    order's start is its documented guess (``"cold"``) or the reduced problem's public-reference
    Stage 1 from it (``"reference"``, :mod:`planners.stage1.reference_starts`). All of them depend on the
    scenario only, so the pivot ignores ``agent``'s report. The run's wall time, where it ran, is its
    ``timings["pipeline"]``.
    """
    started = time.perf_counter()
    run = _leave_one_out(problem, weights, agent, variant, options, cache, allocation)
    return replace(run, timings={**run.timings, "pipeline": time.perf_counter() - started})


def _leave_one_out(problem, weights, agent, variant, options, cache, allocation) -> Allocation:
    loo_weights = [w for j, w in enumerate(weights) if j != agent]
    cache = cache if cache is not None else default_cache()
    reduced = problem.without(agent)
    if VARIANT_SPECS[variant].in_range:
        reduced_range = reference_range(problem, options, cache).without(agent)
        return allocate_in_range(reduced, loo_weights, reduced_range, options, cache, resolve=False)
    if options.loo_guess == "allocation":
        return allocate(reduced, loo_weights, variant, options, cache, guess=allocation.trajectories.without(agent))
    orders = induced_orders(candidate_orders(problem, options.stage1_orders), agent)
    start_of = None  # "cold": each order's documented guess
    if options.loo_guess == "reference":  # the reduced problem's public-reference Stage 1 per order

        def start_of(order):
            return reference_start(reduced, order, options, cache)

    run = allocate(reduced, loo_weights, variant, options, cache, orders=orders, start_of=start_of)
    retry = retry_orders(reduced, orders) if not run.ok else ()
    if not retry:
        return run
    again = allocate(reduced, loo_weights, variant, options, cache, orders=retry, start_of=start_of)
    message = f"{again.message}; after the induced orders failed ({run.message})" if not again.ok else again.message
    return merged(again, (run, again), message)


def submit_leave_one_out(problem: Problem, weights: Weights, variant: str, options: MechanismOptions):
    """Start the leave-one-out pipelines in worker processes before the allocation is computed.

    With cold or reference leave-one-out starts they do not depend on the allocation, so the full pipeline
    (in this process) and the ``N`` leave-one-out pipelines (in ``workers`` processes) overlap.
    Returns the futures, or None when they must run after the allocation (``workers == 1``,
    ``loo_guess == "allocation"``, a single agent, a variant without transfers (P1), or a range
    variant (P6), whose pivots are a few QPs on the range this process holds).
    """
    spec = VARIANT_SPECS[variant]
    if not dispatched(options) or options.loo_guess == "allocation" or problem.n_agents < 2:
        return None
    if not spec.transfers or spec.in_range:
        return None
    # each worker process uses its own process-wide solver cache; results are identical
    return [
        submit(leave_one_out, options.workers, options.pipelines, problem, weights, i, variant, options)
        for i in range(problem.n_agents)
    ]


def dispatched(options: MechanismOptions) -> bool:
    """Whether the leave-one-out pipelines leave this process (a pool of ``workers > 1``, or Ray)."""
    return options.workers > 1 or options.pipelines == "ray"


def _leave_one_out_runs(problem, weights, allocation, variant, options, cache, futures) -> list[Allocation]:
    n = problem.n_agents
    if futures is not None:
        return [f.result() for f in futures]
    if not dispatched(options) or VARIANT_SPECS[variant].in_range:
        return [leave_one_out(problem, weights, i, variant, options, cache, allocation) for i in range(n)]
    args = (variant, options, None, allocation)
    futures = [submit(leave_one_out, options.workers, options.pipelines, problem, weights, i, *args) for i in range(n)]
    return [f.result() for f in futures]


def clarke_pivot_transfers(
    problem: Problem,
    weights: Weights,
    allocation: Allocation,
    variant: str,
    options: MechanismOptions,
    cache: MechanismCache,
    futures=None,
) -> Transfers:
    """Transfers of an ok ``allocation``, re-running ``variant``'s pipeline without each agent.

    A leave-one-out run that fails falls back to the others' reported cost in ``y*`` (source
    ``"fallback"``, transfer zero) and marks the status ``pivot_failed``.
    """
    started = time.perf_counter()
    n = problem.n_agents
    pivot, source, messages, records, calls = np.zeros(n), [], [], [], 0
    if n == 1:  # nobody else: the pivot is an empty sum
        return Transfers(np.zeros(1), np.zeros(1), ("pipeline",), 0, Status.OK, (), (), time.perf_counter() - started)
    runs = _leave_one_out_runs(problem, weights, allocation, variant, options, cache, futures)
    for i, loo in enumerate(runs):
        others_cost = float(np.sum(np.delete(allocation.reported_cost, i)))
        calls += loo.central_calls
        records += loo.records
        if not loo.ok:
            pivot[i] = others_cost
            source.append("fallback")
            messages.append(f"leave-one-out without agent {i} failed ({loo.status}: {loo.message}); pivot fallback")
            continue
        pipeline_cost = float(np.sum(loo.reported_cost))
        if options.pivot == "best" and others_cost < pipeline_cost:
            pivot[i] = others_cost
            source.append("allocation")
        else:
            pivot[i] = pipeline_cost
            source.append("pipeline")
    transfer = np.array([np.sum(np.delete(allocation.reported_cost, i)) for i in range(n)]) - pivot
    status = Status.PIVOT_FAILED if "fallback" in source else Status.OK
    seconds = time.perf_counter() - started
    walls = tuple(float(loo.timings.get("pipeline", np.nan)) for loo in runs)
    return Transfers(pivot, transfer, tuple(source), calls, status, tuple(messages), tuple(records), seconds, walls)
