"""The allocation pipeline: Stage 1, corridor allocation, reconciliation, final re-solve.

Each stage is a function from plain data to plain data; :func:`allocate` chains them for a
variant. Variants differ only in how the split ``mu*`` is chosen (their ``split`` in
:data:`planners.variants.VARIANT_SPECS`): none (P2 flies the Stage-1 trajectory), the even split
(P3), Stage 2's reconciled claims (P1, P4) or the joint QP (P5). Every variant with corridors then
re-solves each agent's QP with ``mu*`` fixed: the allocation ``y*``.
:func:`allocate` runs the pipeline from each candidate passing order and keeps the best.

Over 350 lines: the stages, the checks they share with P6 (:mod:`planners.mechanism.strategyproof`) and the
pipeline that chains them are one unit; split, the pipeline would import each piece back.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from planners.cache import MechanismCache
from planners.corridors.corridor_qp import CorridorData, CorridorQP, CorridorShape, least_mixing
from planners.corridors.joint_qp import JointCorridorQP, JointShape
from planners.corridors.screened_joint_qp import ScreenedJointQP, ScreenedJointShape
from planners.corridors.screened_qp import ScreenedCorridorQP, ScreenedShape
from planners.corridors.screening import screens
from planners.cost import trajectory_cost
from planners.geometry.halfspaces import Halfspaces, build_halfspaces, nominal_margins, reconcile_mixing
from planners.geometry.margins import corridor_gap
from planners.geometry.traffic import obstacle_count
from planners.options import MechanismOptions
from planners.problem import Problem, Weights
from planners.results import AgentPlan, Allocation, SolveRecord, TrajectorySet
from planners.safety import pairwise_min_distance
from planners.solvers.retries import with_fallbacks
from planners.solvers.settings import CORRIDOR_QP_CHAIN, JOINT_QP_CHAIN
from planners.stage1.initial_guess import initial_guess
from planners.stage1.passing_orders import Order, candidate_orders
from planners.stage1.solve import solve_stage1
from planners.status import Status
from planners.variants import VARIANT_SPECS


# -- stages --------------------------------------------------------------------------------------
def corridor_solver(problem: Problem, cache: MechanismCache, profile: str, options: MechanismOptions, fixed: bool):
    """The agent-level corridor QP of ``problem``'s shape and QP ``profile`` from ``cache`` (``fixed``:
    ``mu`` a parameter): with screened rows (:mod:`planners.corridors.screened_qp`) for a PIQP profile
    and a finite ``options.corridor_screen_margin``, else the symbolic QP with every row."""
    dims = (problem.horizon, problem.n_agents - 1, obstacle_count(problem), problem.dynamics.dt, profile)
    shape = CorridorShape(*dims, options.inter_sample_safety, options.qp_max_iter, fixed)
    if screens(profile, options.corridor_screen_margin):
        return cache.solver(ScreenedCorridorQP, ScreenedShape(shape, options.corridor_screen_margin))
    return cache.solver(CorridorQP, shape)


def claim_mixing(
    problem: Problem,
    weights: Weights,
    halfspaces: Halfspaces,
    nominal: TrajectorySet,
    options: MechanismOptions,
    cache: MechanismCache,
) -> tuple[np.ndarray, list[SolveRecord]]:
    """Stage 2: each agent's corridor QP over its own trajectory and ``mu_i.``.

    Ties (``mu`` free where a row is slack) are broken by a penalty ``tie_break * mean(mu)``
    on the cost scaled to one: each agent claims the least space that attains its optimum,
    so two slack claims reconcile to the even split. Returns ``(N, N, T+1)`` claims.
    """
    n = problem.n_agents
    low, high = halfspaces.mixing_bounds(options.bounded_mixing)
    claimed = np.zeros_like(halfspaces.gap)
    records = []
    for a in range(n):
        others = [b for b in range(n) if b != a]
        rows, low_a, high_a = CorridorData.for_agent(halfspaces, a), low[a, others], high[a, others]
        plan = with_fallbacks(
            CORRIDOR_QP_CHAIN[options.qp_backend],
            lambda profile, a=a, rows=rows, low_a=low_a, high_a=high_a: corridor_solver(
                problem, cache, profile, options, False
            ).solve(
                "stage2",
                problem.agents[a],
                problem.dynamics,
                weights[a],
                rows,
                low_a,
                high_a,
                nominal.states[a],
                nominal.controls[a],
                tie_break=options.tie_break,
            ),
        )
        claimed[a, others] = least_mixing(rows, plan.states, problem.dynamics.dt, low_a, high_a)
        records.append(plan.record)
    return claimed, records


def even_mixing(halfspaces: Halfspaces) -> np.ndarray:
    """P3's fixed split ``mu_ij = 1/2``."""
    n = halfspaces.n_agents
    mixing = np.full_like(halfspaces.gap, 0.5)
    mixing[np.arange(n), np.arange(n)] = 0.0
    return mixing


def fixed_split_plan(
    stage: str,
    problem: Problem,
    weights: Weights,
    halfspaces: Halfspaces,
    agent: int,
    split: np.ndarray,
    guess: TrajectorySet,
    options: MechanismOptions,
    cache: MechanismCache,
) -> AgentPlan:
    """``agent``'s corridor QP with its shares ``mu_a. = split (N-1, T+1)`` fixed, from ``guess``
    (the retries of :func:`with_fallbacks` included)."""
    rows = CorridorData.for_agent(halfspaces, agent)
    return with_fallbacks(
        CORRIDOR_QP_CHAIN[options.qp_backend],
        lambda profile: corridor_solver(problem, cache, profile, options, True).solve(
            stage,
            problem.agents[agent],
            problem.dynamics,
            weights[agent],
            rows,
            split,
            split,
            guess.states[agent],
            guess.controls[agent],
        ),
    )


def solve_in_corridors(
    stage: str,
    problem: Problem,
    weights: Weights,
    halfspaces: Halfspaces,
    mixing: np.ndarray,
    guess: TrajectorySet,
    options: MechanismOptions,
    cache: MechanismCache,
) -> tuple[TrajectorySet, np.ndarray, list[SolveRecord]]:
    """Each agent's corridor QP with ``mu*`` fixed (final re-solve or execution).

    Returns the trajectories, each agent's cost under ``weights`` and the solver records.
    """
    n, T = problem.n_agents, problem.horizon
    states, controls = np.zeros((n, T + 1, 4)), np.zeros((n, T, 2))
    costs, records = np.zeros(n), []
    for a in range(n):
        split = mixing[a, [b for b in range(n) if b != a]]
        plan = fixed_split_plan(stage, problem, weights, halfspaces, a, split, guess, options, cache)
        states[a], controls[a], costs[a] = plan.states, plan.controls, plan.cost
        records.append(plan.record)
    return TrajectorySet(states, controls), costs, records


def costs_of(problem: Problem, weights: Weights, trajectories: TrajectorySet) -> np.ndarray:
    """``J_i(y, weights_i)`` for every agent."""
    return np.array(
        [
            trajectory_cost(trajectories.states[i], trajectories.controls[i], a.goal, *weights[i])
            for i, a in enumerate(problem.agents)
        ]
    )


def nominal_gap_failure(problem: Problem, nominal: TrajectorySet) -> str:
    """Why corridors cannot be built around ``nominal`` (too close somewhere), or ""."""
    gap, needed = pairwise_min_distance(nominal.positions), corridor_gap(problem)
    if gap < needed:
        return f"Stage-1 nominal separation {gap:.6g} m < {needed:.6g} m required to build corridors"
    return ""


def inter_sample_failure(problem: Problem, halfspaces: Halfspaces, nominal: TrajectorySet) -> str:
    """Why the inter-sample rows of ``halfspaces`` do not contain ``nominal`` with margin, or ""."""
    pair_gap, obstacle_slack = nominal_margins(halfspaces, nominal.states, problem.dynamics.dt)
    if pair_gap < corridor_gap(problem) or obstacle_slack < 0:
        return (
            f"Stage-1 nominal inter-sample margins (pair gap {pair_gap:.6g} m, obstacle slack "
            f"{obstacle_slack:.3g} m) too small to build inter-sample corridors"
        )
    return ""


def solve_joint_qp(
    problem: Problem,
    weights: Weights,
    halfspaces: Halfspaces,
    nominal: TrajectorySet,
    options: MechanismOptions,
    cache: MechanismCache,
):
    """P5's joint corridor QP over all agents and splits (its retry chain
    :data:`planners.solvers.settings.JOINT_QP_CHAIN`), the solver from ``cache``: with screened rows
    (:mod:`planners.corridors.screened_joint_qp`) for a PIQP profile and a finite
    ``options.joint_screen_margin``, else the symbolic QP with every row."""

    def solve(profile: str):
        dims = (problem.n_agents, problem.horizon, obstacle_count(problem), problem.dynamics.dt, profile)
        shape = JointShape(*dims, options.inter_sample_safety, options.qp_max_iter)
        if screens(profile, options.joint_screen_margin):
            solver = cache.solver(ScreenedJointQP, ScreenedJointShape(shape, options.joint_screen_margin))
        else:
            solver = cache.solver(JointCorridorQP, shape)
        return solver.solve(problem, weights, halfspaces, nominal, options.bounded_mixing, options.tie_break)

    return with_fallbacks(JOINT_QP_CHAIN[options.qp_backend], solve)


def final_resolve_failure(records: Sequence[SolveRecord]) -> str:
    """Which agents' final re-solves failed (the first one's status), or ""."""
    infeasible = [a for a, r in enumerate(records) if not r.success]
    if not infeasible:
        return ""
    return f"final corridor re-solve failed for agent(s) {infeasible} ({records[infeasible[0]].return_status})"


def merged(chosen: Allocation, runs: Sequence[Allocation], message: str) -> Allocation:
    """``chosen`` with the calls, records, timings and candidate counts of all ``runs`` (it is one of them)."""
    timings: dict[str, float] = {}
    for run in runs:
        for key, seconds in run.timings.items():
            timings[key] = timings.get(key, 0.0) + seconds
    return replace(
        chosen,
        message=message,
        central_calls=sum(run.central_calls for run in runs),
        records=tuple(record for run in runs for record in run.records),
        timings=timings,
        candidates=sum(run.candidates for run in runs),
        pruned=sum(run.pruned for run in runs),
    )


# -- the pipeline --------------------------------------------------------------------------------
def allocate(
    problem: Problem,
    weights: Weights,
    variant: str,
    options: MechanismOptions,
    cache: MechanismCache,
    guess: TrajectorySet | None = None,
    orders: Sequence[Order | None] | None = None,
    start_of: Callable[[Order | None], TrajectorySet] | None = None,
) -> Allocation:
    """Run the allocation pipeline of ``variant`` for reported ``weights`` from every candidate
    passing order and keep the best (docs/design.md#passing-orders).

    ``orders`` defaults to :func:`planners.stage1.passing_orders.candidate_orders` of
    ``options.stage1_orders`` (a leave-one-out run passes the induced orders). The whole pipeline
    runs from each order's start and the candidate with the lowest final *reported social cost*
    ``sum_i J_i(y*, theta~_i)`` wins, ties to the earlier candidate: that is the quantity the
    transfers and the incentive argument are about, and the corridor QPs after Stage 1 cost little
    beside it (a lower Stage-1 objective did not always give a lower final cost when measured).
    With a ``guess`` (``loo_guess="allocation"``) the pipeline runs once from it. ``start_of(order)``
    is Stage 1's start for each order (default: the order's documented guess; a leave-one-out run
    with ``loo_guess="reference"`` passes :func:`planners.stage1.reference_starts.reference_start`).
    With moving obstacles, when every candidate fails in Stage 1 the pipeline runs once more from
    the slowest start (:func:`planners.stage1.initial_guess.initial_guess`): it depends on the
    problem and on whether the others failed, so a pivot's run still ignores the left-out agent.
    """
    if guess is not None:
        return allocate_from(problem, weights, variant, options, cache, guess)
    candidates = tuple(orders) if orders is not None else candidate_orders(problem, options.stage1_orders)
    if start_of is None:

        def start_of(order: Order | None) -> TrajectorySet:
            return TrajectorySet(*initial_guess(problem, order))

    runs = [allocate_from(problem, weights, variant, options, cache, start_of(order), order) for order in candidates]
    if problem.moving_obstacles and all(run.status is Status.STAGE1_FAILED for run in runs):
        # every start failed in Stage 1 beside the traffic: once more from the slowest start
        slowest = TrajectorySet(*initial_guess(problem, slowest=True))
        runs.append(allocate_from(problem, weights, variant, options, cache, slowest, None))
    ok = [run for run in runs if run.ok]
    best = min(ok, key=lambda run: float(np.sum(run.reported_cost))) if ok else runs[0]  # min keeps the first tie
    if len(runs) == 1:
        return best
    message = best.message if ok else f"all {len(runs)} candidate passing orders failed; the first: {best.message}"
    return merged(best, runs, message)


def allocate_from(
    problem: Problem,
    weights: Weights,
    variant: str,
    options: MechanismOptions,
    cache: MechanismCache,
    start: TrajectorySet | None = None,
    order: Order | None = None,
) -> Allocation:
    """The pipeline of ``variant`` once, Stage 1 from ``start`` (the documented guess if None);
    ``order`` is recorded as the allocation's ``stage1_order``."""
    n, spec = problem.n_agents, VARIANT_SPECS[variant]
    calls = spec.calls(n)
    timings: dict[str, float] = {}
    records: list[SolveRecord] = []

    def result(status: Status, message: str = "", **parts) -> Allocation:
        parts.setdefault("reported_cost", np.full(n, np.nan))
        parts.setdefault("trajectories", None)
        return Allocation(
            status, message, central_calls=calls, records=tuple(records), timings=timings, stage1_order=order, **parts
        )

    started = time.perf_counter()
    stage1 = solve_stage1(problem, weights, options, cache, start)
    timings["stage1"] = time.perf_counter() - started
    records.append(stage1.record)
    nominal = stage1.trajectories
    if not stage1.record.success:
        return result(
            Status.STAGE1_FAILED, f"Stage 1 did not converge ({stage1.record.return_status})", nominal=nominal
        )
    if msg := nominal_gap_failure(problem, nominal):
        return result(Status.STAGE1_FAILED, msg, nominal=nominal)
    if not spec.corridors:
        costs = costs_of(problem, weights, nominal)
        return result(Status.OK, trajectories=nominal, reported_cost=costs, nominal=nominal)

    halfspaces = build_halfspaces(problem, nominal.positions, nominal.states if options.inter_sample_safety else None)
    # the inter-sample rows need the nominal's interval margins too
    if options.inter_sample_safety and (msg := inter_sample_failure(problem, halfspaces, nominal)):
        return result(Status.STAGE1_FAILED, msg, nominal=nominal)
    started = time.perf_counter()
    if spec.split == "even":
        mixing = even_mixing(halfspaces)
    elif spec.split == "joint":
        joint = solve_joint_qp(problem, weights, halfspaces, nominal, options, cache)
        records.append(joint.record)
        if not joint.record.success:
            msg = f"joint corridor QP failed ({joint.record.return_status})"
            return result(Status.CORRIDOR_FAILED, msg, nominal=nominal, halfspaces=halfspaces)
        mixing = joint.mixing
    else:  # "claims"
        claimed, stage2_records = claim_mixing(problem, weights, halfspaces, nominal, options, cache)
        records.extend(stage2_records)
        failures = [r for r in stage2_records if not r.success]
        if failures:
            msg = f"Stage-2 corridor QP failed for {len(failures)} agent(s) ({failures[0].return_status})"
            return result(Status.CORRIDOR_FAILED, msg, nominal=nominal, halfspaces=halfspaces)
        mixing = reconcile_mixing(claimed)
    timings["stage2"] = time.perf_counter() - started

    started = time.perf_counter()
    final, reported, final_records = solve_in_corridors(
        "final", problem, weights, halfspaces, mixing, nominal, options, cache
    )
    timings["final"] = time.perf_counter() - started
    records.extend(final_records)
    if msg := final_resolve_failure(final_records):
        return result(Status.FINAL_INFEASIBLE, msg, nominal=nominal, halfspaces=halfspaces, mixing=mixing)
    parts = dict(nominal=nominal, halfspaces=halfspaces, mixing=mixing)
    return result(Status.OK, trajectories=final, reported_cost=reported, **parts)
