"""P6: strategyproof by construction, a maximal-in-range VCG mechanism (docs/design.md#p6-maximal-in-range).

1. *Range.* For every candidate passing order ``k`` (:mod:`planners.stage1.passing_orders`, option
   ``stage1_orders``), Stage 1 is solved with the agents' **public reference types**
   (:func:`planners.problem.reference_type`; default the paper's nominal ``Q``, ``Qf = Q``, ``R``),
   never with the reports, from order ``k``'s start. Its halfspace library (section 3) with every
   ``mu_ij,t`` free in ``[r_c/d, 1 - r_c/d]`` is candidate ``k``. The range depends on the scenario
   alone: it is built once per scenario and kept in the :class:`planners.MechanismCache`. Starts
   whose reference solve fails are left out, and so are references that pass the bottleneck in
   the same order as another one (:func:`planners.stage1.passing_orders.realized_order`): of those only
   the lowest reference objective stays, at the place of the first (a later one replaces it only
   when lower by more than :data:`TWIN_TIE`, so two starts that reach the same reference point keep
   the first on every machine). Both depend on the scenario alone, so the range stays
   report-independent, with one candidate per passing order reached.
2. *Allocation.* For each candidate, P5's joint convex QP over all trajectories and all ``mu``
   minimizes ``sum_i J_i(theta~_i)``; the candidate with the lowest reported social cost wins
   (ties to the earlier candidate), and every agent re-solves in the winning corridors with
   ``mu*`` fixed (the allocation ``y*``, as in P5).
3. *Pivot* of ``i``: the same minimum over the same candidates with ``i`` and every row that
   involves ``i`` removed (:meth:`ReferenceRange.without`). ``y*`` without ``i`` is feasible there,
   so ``t_i >= 0`` up to the QP tolerance.
4. *Execution* as in section 3, in the winning corridors with the true types.

*Pruning* (a computation shortcut, not a change of the rule). Before any joint QP, every
candidate gets a lower bound on its optimum, ``sum_a min J_a(theta~_a)`` with each agent alone in
the widest corridor any split gives it (``mu_ab`` at its upper bound ``1 - r_c/d``): the joint
problem's feasible set, seen from agent ``a``, lies inside that one, so the bound is below the
joint optimum (:func:`relaxed_cost_bound`). The candidates are solved in the order of their
bounds, and a candidate whose bound is above the best reported social cost found so far by more
than :data:`PRUNE_MARGIN` cannot win and is not solved. The winner is the one the full
enumeration picks (lowest cost, ties to the earlier candidate), bit for bit. The single-agent
bound QPs depend on the report only through the direction of each agent's weights
(``J_a(s theta) = s J_a(theta)``), so they are kept per candidate and direction: with scalar
multipliers they are solved once per scenario. On ``paper-nominal`` the bounds are within 2e-4
of the joint optima, and nearly every losing candidate is pruned.

Why truth is dominant: agent ``i``'s value for a corridor is ``-min J_i(theta_i)`` over it; the
allocation maximizes the sum of the reported values over a report-independent range (each
candidate is a convex QP solved to tolerance, the candidates are enumerated) and the pivot ignores
``i``'s report. What remains is numerical: the QP tolerance, and the tie-break
``w sum (mu - 1/2)^2 / n_mu`` of the joint QP, which moves the optimum by at most ``w / 4`` of the
normalized cost, i.e. a regret of at most about ``tie_break / 4`` times the reported social cost
at the candidate's reference (``tie_break = 1e-6``: 2.5e-7 relative).

The price: the corridors follow reference trajectories, not the reports, so the social
valuation can be below P4's when the reports are far from the reference.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from planners.cache import MechanismCache
from planners.geometry.halfspaces import Halfspaces, build_halfspaces
from planners.mechanism.allocation import (
    costs_of,
    final_resolve_failure,
    fixed_split_plan,
    inter_sample_failure,
    nominal_gap_failure,
    solve_in_corridors,
    solve_joint_qp,
)
from planners.options import MechanismOptions
from planners.problem import Problem, Weights, reference_type
from planners.results import Allocation, SolveRecord, TrajectorySet
from planners.serialization import scenario_digest
from planners.stage1.initial_guess import initial_guess
from planners.stage1.passing_orders import Order, candidate_orders, realized_order
from planners.stage1.solve import solve_stage1
from planners.status import Status

#: a candidate whose lower bound exceeds the best reported social cost so far by more than this
#: (relative) is not solved; far above the QP tolerance (1e-9) and the tie-break's shift (2.5e-7)
PRUNE_MARGIN = 1e-6
#: a reference that passes as an earlier kept one replaces it only when its objective is lower by
#: more than this (relative): two starts that converge to the same reference point differ by rounding
#: (3e-16 on Monte Carlo draw 3), which would otherwise pick the start by the CPU's last bits
TWIN_TIE = 1e-9
#: single-agent bounds kept per candidate (agent, weight direction) before the store is emptied
_BOUNDS_KEPT = 512


@dataclass(frozen=True, eq=False)
class ReferenceCandidate:
    """One element of the range: the reference trajectories of ``order`` and their corridors.

    ``bounds`` keeps :func:`agent_cost_bound`'s single-agent minima per (agent, weight direction).
    """

    order: Order | None
    nominal: TrajectorySet
    halfspaces: Halfspaces
    bounds: dict = field(default_factory=dict, repr=False)

    def without(self, agent: int) -> ReferenceCandidate:
        return ReferenceCandidate(self.order, self.nominal.without(agent), self.halfspaces.without(agent))


@dataclass(frozen=True, eq=False)
class ReferenceRange:
    """The report-independent range of P6 for one scenario (and the solves that built it)."""

    candidates: tuple[ReferenceCandidate, ...]
    records: tuple[SolveRecord, ...]
    dropped: tuple[str, ...]  # why each left-out order was left out
    seconds: float
    reduced: dict = field(default_factory=dict, repr=False)  # agent -> the range without it

    def without(self, agent: int) -> ReferenceRange:
        """The range of the pivot problem of ``agent`` (kept, so its candidates keep their bounds)."""
        if agent not in self.reduced:
            self.reduced[agent] = replace(self, candidates=tuple(c.without(agent) for c in self.candidates), reduced={})
        return self.reduced[agent]


def range_key(problem: Problem, options: MechanismOptions) -> str:
    """What the range depends on: the scenario's data (not its name) and the Stage-1 options."""
    return scenario_digest(problem, options={"stage1_orders": options.stage1_orders, **options.stage1_settings()})


def reference_range(problem: Problem, options: MechanismOptions, cache: MechanismCache) -> ReferenceRange:
    """The range of ``problem``, built on the first call and then taken from ``cache``."""
    return cache.reference_range(range_key(problem, options), lambda: build_reference_range(problem, options, cache))


def build_reference_range(problem: Problem, options: MechanismOptions, cache: MechanismCache) -> ReferenceRange:
    """Stage 1 with the public reference types from every candidate order's start."""
    started = time.perf_counter()
    weights = [reference_type(a) for a in problem.agents]
    inter_sample = options.inter_sample_safety
    candidates, records, dropped = [], [], []
    for order in candidate_orders(problem, options.stage1_orders):
        start = TrajectorySet(*initial_guess(problem, order))
        stage1 = solve_stage1(problem, weights, options, cache, start)
        records.append(stage1.record)
        nominal = stage1.trajectories
        if not stage1.record.success:
            dropped.append(f"order {order}: reference Stage 1 failed ({stage1.record.return_status})")
            continue
        if failure := nominal_gap_failure(problem, nominal):
            dropped.append(f"order {order}: {failure}")
            continue
        halfspaces = build_halfspaces(problem, nominal.positions, nominal.states if inter_sample else None)
        if inter_sample and (failure := inter_sample_failure(problem, halfspaces, nominal)):
            dropped.append(f"order {order}: {failure}")
            continue
        passed = realized_order(problem, nominal.positions)
        twin = next((k for k, (_, _, other) in enumerate(candidates) if other == passed), None)
        entry = (stage1.objective, ReferenceCandidate(order, nominal, halfspaces), passed)
        if twin is None:
            candidates.append(entry)
        elif stage1.objective < candidates[twin][0] - TWIN_TIE * abs(candidates[twin][0]):
            dropped.append(f"order {candidates[twin][1].order}: passes as {passed}, as order {order} does, higher")
            candidates[twin] = entry
        else:
            dropped.append(f"order {order}: passes as {passed}, as order {candidates[twin][1].order} does, higher")
    if not candidates and problem.moving_obstacles:  # every start failed beside the traffic: the slowest one
        start = TrajectorySet(*initial_guess(problem, slowest=True))
        stage1 = solve_stage1(problem, weights, options, cache, start)
        records.append(stage1.record)
        nominal = stage1.trajectories
        halfspaces = build_halfspaces(problem, nominal.positions, nominal.states if inter_sample else None)
        failure = "" if stage1.record.success else f"reference Stage 1 failed ({stage1.record.return_status})"
        failure = failure or nominal_gap_failure(problem, nominal)
        failure = failure or (inter_sample_failure(problem, halfspaces, nominal) if inter_sample else "")
        if failure:
            dropped.append(f"the slowest start: {failure}")
        else:
            candidates.append((stage1.objective, ReferenceCandidate(None, nominal, halfspaces), None))
    kept = tuple(candidate for _, candidate, _ in candidates)
    return ReferenceRange(kept, tuple(records), tuple(dropped), time.perf_counter() - started)


def agent_cost_bound(
    problem: Problem,
    weights: Weights,
    candidate: ReferenceCandidate,
    agent: int,
    options: MechanismOptions,
    cache: MechanismCache,
) -> float:
    """``min J_a(theta~_a)`` for ``agent`` alone in candidate's widest corridor (every ``mu_ab`` at
    its upper bound), a lower bound on its cost in any allocation of the candidate; ``-inf`` when
    the QP fails. Kept per weight direction and scaled: ``min J_a(s theta) = s min J_a(theta)``."""
    Q, Qf, R = weights[agent]
    scale = float(np.sum(Q) + np.sum(Qf) + np.sum(R))
    scale = scale if scale > 0 else 1.0
    direction = np.round(np.concatenate([np.ravel(m) for m in (Q, Qf, R)]) / scale, 12).tobytes()
    # and every option the bound QP reads (the range is shared by runs with other ones)
    key = (agent, direction, options.bounded_mixing, options.qp_backend, options.qp_max_iter)
    if key not in candidate.bounds:
        if len(candidate.bounds) >= _BOUNDS_KEPT:
            candidate.bounds.clear()
        others = [b for b in range(problem.n_agents) if b != agent]
        widest = candidate.halfspaces.mixing_bounds(options.bounded_mixing)[1][agent, others]
        plan = fixed_split_plan(
            "bound", problem, weights, candidate.halfspaces, agent, widest, candidate.nominal, options, cache
        )
        candidate.bounds[key] = plan.cost / scale if plan.record.success else -np.inf
    return scale * candidate.bounds[key]


def relaxed_cost_bound(
    problem: Problem, weights: Weights, candidate: ReferenceCandidate, options: MechanismOptions, cache: MechanismCache
) -> float:
    """A lower bound on the candidate's joint optimum: ``sum_a`` :func:`agent_cost_bound`."""
    return sum(agent_cost_bound(problem, weights, candidate, a, options, cache) for a in range(problem.n_agents))


def allocate_in_range(
    problem: Problem,
    weights: Weights,
    reference: ReferenceRange,
    options: MechanismOptions,
    cache: MechanismCache,
    resolve: bool = True,
) -> Allocation:
    """``y*``: the lowest reported social cost over the range (one joint QP per candidate).

    ``problem``, ``weights`` and ``reference`` describe the same agents (for a pivot: the problem
    and the range without agent ``i``). With ``resolve`` the agents re-solve in the winning
    corridors with ``mu*`` fixed: the joint QP is accurate to its tolerance on the *sum* of the
    costs, the re-solve gives each agent's own cost to that tolerance (a low-weight agent beside a
    x100 report needs it). A pivot needs only the sum and skips it (``resolve=False``).

    The candidates are solved in the order of :func:`relaxed_cost_bound`; one whose bound is
    above the best cost so far by more than :data:`PRUNE_MARGIN` is not solved (it cannot win), and
    the winner is compared on ``(cost, candidate index)``, so it is the full enumeration's. The
    central calls are counted per candidate joint QP plus the re-solve, as the rule defines them
    (``pruned`` says how many of those joint QPs the bounds made unnecessary); the reference
    solves are scenario data and are not counted.
    """
    n, K = problem.n_agents, len(reference.candidates)
    calls = K + 1 if resolve else K
    timings: dict[str, float] = {}
    if not K:
        message = "P6 has no reference candidate: " + "; ".join(reference.dropped)
        return Allocation(Status.STAGE1_FAILED, message, None, np.full(n, np.nan), central_calls=calls, candidates=0)

    started = time.perf_counter()
    # one candidate: nothing to prune, no bound to compute
    bounds = [relaxed_cost_bound(problem, weights, c, options, cache) for c in reference.candidates] if K > 1 else [0.0]
    timings["bounds"] = time.perf_counter() - started
    started = time.perf_counter()
    records, best, best_key, failures, pruned = [], None, (np.inf, K), [], 0
    for k in sorted(range(K), key=lambda k: (bounds[k], k)):
        if bounds[k] > best_key[0] * (1.0 + PRUNE_MARGIN):
            pruned += 1  # its optimum is at least its bound: it cannot win
            continue
        candidate = reference.candidates[k]
        joint = solve_joint_qp(problem, weights, candidate.halfspaces, candidate.nominal, options, cache)
        records.append(joint.record)
        if not joint.record.success:
            failures.append(f"order {candidate.order}: joint QP {joint.record.return_status}")
            continue
        costs = costs_of(problem, weights, joint.trajectories)
        if (float(costs.sum()), k) < best_key:  # ties go to the earlier candidate
            best, best_key = (candidate, joint, costs), (float(costs.sum()), k)
    timings["stage2"] = time.perf_counter() - started
    if best is None:
        message = "every P6 joint corridor QP failed (" + "; ".join(failures) + ")"
        return Allocation(
            Status.CORRIDOR_FAILED, message, None, np.full(n, np.nan), central_calls=calls,
            records=tuple(records), timings=timings, candidates=K, pruned=pruned,
        )  # fmt: skip
    candidate, joint, reported = best
    final, final_records = joint.trajectories, []
    if resolve:
        started = time.perf_counter()
        final, reported, final_records = solve_in_corridors(
            "final", problem, weights, candidate.halfspaces, joint.mixing, candidate.nominal, options, cache
        )
        timings["final"] = time.perf_counter() - started
        records.extend(final_records)
    parts = dict(
        nominal=candidate.nominal,
        halfspaces=candidate.halfspaces,
        mixing=joint.mixing,
        central_calls=calls,
        records=tuple(records),
        timings=timings,
        stage1_order=candidate.order,
        candidates=K,
        pruned=pruned,
    )
    if message := final_resolve_failure(final_records):
        return Allocation(Status.FINAL_INFEASIBLE, message, None, np.full(n, np.nan), **parts)
    message = "; ".join(failures)  # candidates whose joint QP failed (empty when none did)
    return Allocation(Status.OK, message, final, reported, **parts)
