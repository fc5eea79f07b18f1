"""Stage 1 that converges: the SCP's coarse phase, then the lifted NLP (:mod:`planners.stage1.lifted`)
solved by IPOPT, with check-and-add over every item.

1. The coarse phase of :class:`planners.stage1.scp.CentralSCP` forms the passing order and stops
   where its fine phase would start, at ``z^c`` with its last QP's multipliers.
2. The items ``S``: those of that QP and those with margin at most ``screen_margin`` at ``z^c``.
   The start: ``n_k`` the best separating direction of ``Q_k(z^c)``
   (:func:`planners.geometry.bezier.separating_direction`), ``lambda_km`` the QP's multipliers,
   ``sigma_k = 1/2 sum_m lambda_km n_k'Q_k^m`` (the resultant's length, so the start balances the
   forces along ``n_k`` as well as the QP's multipliers allow) and the QP's dynamics multipliers.
3. IPOPT on the lifted NLP of ``S`` from that start. Then every item is checked at the solution with
   its best separating direction: items outside ``S`` with margin at most ``add_margin`` are added
   and IPOPT restarts from the solution (the new items at zero multipliers). An item outside ``S``
   with a positive margin is certified by that direction with zero multipliers, so the last
   solution is a KKT point of the lifted NLP over *all* items.
3b. A solve whose objective has stopped moving (``stall_window`` IPOPT iterations within
   ``stall_tol`` relative, its least KKT residual over them at least ``stall_ratio`` times the
   least before, its rows, norms and dynamics held) is stopped there and restarted from
   its point as the polish starts (step 5: the items and multipliers of the SCP's fine QP at that
   point), carrying its items. On a contact carried by the two intervals that share its sample
   point the limit KKT matrix is singular, and IPOPT's dual infeasibility then falls linearly while
   the point no longer moves: on paper-scaling N = 5 without agent 0 (x100 report) the first
   solve stops at iteration 108 of what were 724, and the lifted phase ends after 205 IPOPT
   iterations in all instead of 914, 7e-13 (relative) from where it ended before.
4. When a restart fails (the items it added were crossed at the earlier solution, and IPOPT cannot
   uncross them from there: paper-scaling N = 10 without agent 6 reports the problem infeasible),
   IPOPT solves again from the coarse end, where they are not crossed, carrying every item so far;
   check-and-add then goes on as in step 3. A first solve from the coarse end that fails ends the
   lifted phase.
5. The polish: IPOPT once more from the certified point, started as the reference
   (:func:`lifted_reference`) starts, with the items and multipliers of the SCP's fine QP at that
   point instead of IPOPT's own. Its end is kept when it is certified (every item) and lower. On the
   degenerate contacts a residual within ``kkt_tol`` does not pin the cost: paper-scaling N = 10 with
   the x100 report, the allocation and the problem without agent 1 end 1.1e-7 and 2.1e-7 above the
   polished point, which a second polish lowers by no more than 1e-11 (38-43 IPOPT iterations,
   2-5 s, against Stage 1s of 16-41 s).

Departure from a hand-written interior-point method: IPOPT with MUMPS *is* a primal-dual interior
point method with inertia correction on a sparse symmetric indefinite LDL' factorization; the
lifted NLP is written as a CasADi ``MX`` graph of a few sparse products, so building it costs
little at any item count. A hand-written interior point with QDLDL was prototyped against it: its
factorizations are 4-7x cheaper, but it needs more iterations than IPOPT (docs/performance.md, "What
limits it"), so IPOPT stays; on large NLPs it is made to carry its Hessian perturbation from one
iteration to the next, the hand-written solver's one saving that IPOPT can have
(``LiftedSettings.carry_perturbation_from``). When IPOPT fails, or the solution is not certified
or its scaled KKT residual is above ``kkt_tol``, the plain SCP runs from the guess instead (the
record says so).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from planners.problem import Problem
from planners.results import SolveRecord, Stage1Result, TrajectorySet
from planners.solvers.settings import (
    LiftedSettings,
    SCPSettings,
)
from planners.stage1.lifted import LiftedNLP, LiftedPoint, LiftedSolution, kkt_residual, solve_lifted_ipopt
from planners.stage1.nlp import CentralShape, total_cost
from planners.stage1.scp import CentralSCP, CoarseEnd


@dataclass(frozen=True)
class FineReport:
    """What the lifted phase did: IPOPT iterations and solves, the solves that started at the coarse
    end again after a failed restart (``returns``, module docstring step 4), the items of the last
    solve, the scaled KKT residual and the least margin over every item at the end, IPOPT's last
    status, seconds (``build`` of the IPOPT graphs, ``solve`` inside IPOPT), ``polished``, how much
    the kept polish (step 5) lowered the objective, relative (0 when it was not run or not kept), and
    ``stalls``, the solves stopped where their objective had stopped moving (step 3b)."""

    iterations: int
    solves: int
    returns: int
    items: int
    kkt: float
    margin: float
    status: str
    build_seconds: float
    solve_seconds: float
    polished: float = 0.0
    stalls: int = 0


class CentralLifted:
    """Stage 1 = the SCP's coarse phase + IPOPT on the lifted NLP, for one :class:`CentralShape`."""

    def __init__(self, shape: CentralShape, settings: LiftedSettings | None = None) -> None:
        self.shape = shape
        self.settings = settings or LiftedSettings()
        self.scp = CentralSCP(shape, SCPSettings(coarse_trust_region=self.settings.coarse_trust_region))
        self.rows, self.layout = self.scp.rows, self.scp.layout
        self.last_report: FineReport | None = None

    def start(
        self, problem: Problem, end: CoarseEnd, required: np.ndarray, carried: np.ndarray | None = None
    ) -> tuple[np.ndarray, LiftedPoint]:
        """The items ``S`` and the warm start at the coarse end (module docstring, step 2), with the
        items ``carried`` (indices) as well when given (step 4)."""
        relative = self.rows.relative(problem, end.z)
        directions = self.rows.directions(relative)
        active = self.rows.margins(relative, directions, required) <= self.settings.screen_margin
        active[end.items] = True
        if carried is not None:
            active[carried] = True
        items = np.flatnonzero(active)
        M = self.rows.rows_per_item
        lam = np.zeros((self.rows.size, M))
        lam[end.items] = np.maximum(end.duals.reshape(-1, M), 0.0)
        lam = lam[items]
        n = directions[items]
        sigma = 0.5 * np.maximum(np.sum(lam * np.einsum("kmc,kc->km", relative[items], n), axis=1), 0.0)
        y = None if end.solution.equality_duals is None else -end.solution.equality_duals
        return items, LiftedPoint(end.z, n, lam, sigma, y)

    def fine(self, problem: Problem, weights, data: dict, end: CoarseEnd) -> tuple[LiftedPoint | None, FineReport]:
        """The lifted phase from the coarse end, with check-and-add between IPOPT solves (steps 2-4)."""
        settings, rows, M = self.settings, self.rows, self.rows.rows_per_item
        required = rows.required(problem)
        items, start = self.start(problem, end, required)
        iterations = solves = returns = stalls = 0
        built = solved = 0.0
        from_coarse = True  # this solve starts at the coarse end, not at an earlier solution
        stall = True  # this solve may stop where its point settles (step 3b)
        while True:
            nlp = LiftedNLP.build(rows, problem, data, items, required)
            # the last solve the restart limit allows runs to IPOPT's own end
            solution = solve_lifted_ipopt(nlp, start, settings, stall=stall and solves < settings.max_restarts)
            stall = True
            iterations, solves = iterations + solution.iterations, solves + 1
            built, solved = built + solution.build_seconds, solved + solution.solve_seconds
            if solution.stalled:  # step 3b
                trajectories = TrajectorySet(*self.layout.split(solution.point.z))
                at_items, at_start, at = self.restart_start(problem, weights, trajectories, items)
                if at.solution.solved:  # the loop builds the NLP of these items on the QP's data
                    data, items, start = at.data, at_items, at_start
                else:  # no fine QP to start from: IPOPT goes on from its point, to its own end
                    start, stall = solution.point, False
                from_coarse, stalls = False, stalls + 1
                continue
            if not solution.success and not from_coarse and solves <= settings.max_restarts:
                items, start = self.start(problem, end, required, carried=items)  # step 4
                data, from_coarse, returns = end.data, True, returns + 1
                continue
            from_coarse = False
            point = solution.point
            relative = rows.relative(problem, point.z)
            directions = rows.directions(relative)
            margins = rows.margins(relative, directions, required)
            outside = np.ones(rows.size, dtype=bool)
            outside[items] = False
            added = outside & (margins <= settings.add_margin)
            if not solution.success or not added.any() or solves > settings.max_restarts:
                break
            # restart from the solution with the new items (best directions, zero multipliers)
            lam, sigma, n = np.zeros((rows.size, M)), np.zeros(rows.size), directions.copy()
            lam[items], sigma[items], n[items] = point.lam, point.sigma, point.n
            items = np.flatnonzero(~outside | added)
            start = LiftedPoint(point.z, n[items], lam[items], sigma[items], point.y, point.w)
        kkt = kkt_residual(nlp, point, settings) if solution.success else np.inf
        status = solution.status if solution.success else f"ipopt {solution.status}"
        report = FineReport(
            iterations, solves, returns, len(items), kkt, float(margins.min()), status, built, solved, stalls=stalls
        )
        certified = solution.success and report.margin >= -settings.certify_tol and kkt <= settings.kkt_tol
        return (point if certified else None), report

    def restart_start(
        self, problem: Problem, weights, trajectories: TrajectorySet, carried: np.ndarray | None = None
    ) -> tuple[np.ndarray, LiftedPoint, CoarseEnd]:
        """The items and warm start of a lifted solve at ``trajectories``: the items with margin at
        most ``screen_margin`` there, those of the SCP's fine QP at that point and those ``carried``,
        with that QP's multipliers (step 2's start, at a point instead of the coarse end); and that QP
        (its ``data`` and whether it solved)."""
        end = self.scp.fine_qp_at(problem, weights, trajectories, self.settings.screen_margin)
        items, start = self.start(problem, end, self.rows.required(problem), carried)
        return items, start, end

    def restart_at(
        self, problem: Problem, weights, trajectories: TrajectorySet
    ) -> tuple[LiftedNLP, LiftedPoint, CoarseEnd]:
        """:meth:`restart_start` with its lifted NLP built (the polish, the reference)."""
        items, start, end = self.restart_start(problem, weights, trajectories)
        return LiftedNLP.build(self.rows, problem, end.data, items, self.rows.required(problem)), start, end

    def polish(
        self, problem: Problem, weights, point: LiftedPoint, report: FineReport
    ) -> tuple[LiftedPoint, FineReport]:
        """Step 5 of the module docstring: IPOPT from the certified ``point`` with the fine QP's items and
        multipliers there; its end replaces ``point`` when it is certified over every item and lower."""
        settings, rows = self.settings, self.rows
        trajectories = TrajectorySet(*self.layout.split(point.z))
        nlp, start, at = self.restart_at(problem, weights, trajectories)
        if not at.solution.solved:  # no multipliers to start from: keep the point
            return point, report
        required = rows.required(problem)
        solution = solve_lifted_ipopt(nlp, start, settings)
        report = replace(
            report,
            iterations=report.iterations + solution.iterations,
            solves=report.solves + 1,
            build_seconds=report.build_seconds + solution.build_seconds,
            solve_seconds=report.solve_seconds + solution.solve_seconds,
        )
        if not solution.success:
            return point, report
        polished = solution.point
        relative = rows.relative(problem, polished.z)
        margin = float(rows.margins(relative, rows.directions(relative), required).min())
        kkt = kkt_residual(nlp, polished, settings)
        before = total_cost(problem, weights, trajectories)
        after = total_cost(problem, weights, TrajectorySet(*self.layout.split(polished.z)))
        if margin < -settings.certify_tol or kkt > settings.kkt_tol or not after < before:
            return point, report
        gain = float((before - after) / max(abs(before), np.finfo(float).tiny))
        kept = replace(report, items=nlp.n_items, kkt=kkt, margin=margin, status=solution.status, polished=gain)
        return polished, kept

    def solve(self, problem: Problem, weights, guess: TrajectorySet) -> Stage1Result:
        """Stage 1 from ``guess``: coarse SCP, lifted phase; the plain SCP when the lifted phase fails."""
        started = time.perf_counter()
        if self.rows.size == 0:  # no pair or obstacle items (one agent in open space): one convex QP, exact
            return self.scp.solve(problem, weights, guess)
        coarse = self.scp.solve(problem, weights, guess, coarse_only=True)
        end = self.scp.coarse_end
        if end is None:  # the coarse phase itself failed: its result says how
            return coarse
        point, report = self.fine(problem, weights, end.data, end)
        if point is not None and self.settings.polish:
            point, report = self.polish(problem, weights, point, report)
        self.last_report = report
        if point is None:
            fallback = self.scp.resume()  # the plain SCP from the guess, its coarse phase not run again
            status = (
                f"scp after lifted ({report.status}, KKT {report.kkt:.1e}, margin {report.margin:.1e}): "
                f"{fallback.record.return_status}"
            )
            record = SolveRecord(
                "stage1", fallback.record.success, status, fallback.record.iterations, time.perf_counter() - started
            )
            return Stage1Result(fallback.trajectories, fallback.objective, record)
        trajectories = TrajectorySet(*self.layout.split(point.z))
        # the coarse phase's notes ("2 elastic QPs", ...) stay in the record (the bench counts them)
        notes = coarse.record.return_status.removeprefix("coarse_finished").strip(" ()")
        returned = f" ({report.returns} from the coarse end again)" if report.returns else ""
        returned += f" ({report.stalls} stalled)" if report.stalls else ""
        polished = f", polish lowered it {report.polished:.1e}" if report.polished else ""
        status = (
            f"converged ({coarse.record.iterations} coarse SCP iterations, {report.iterations} IPOPT iterations "
            f"in {report.solves} solves{returned}, {report.items} items, KKT {report.kkt:.1e}{polished}"
            f"{', ' + notes if notes else ''})"
        )
        iterations = coarse.record.iterations + report.iterations
        record = SolveRecord("stage1", True, status, iterations, time.perf_counter() - started)
        return Stage1Result(trajectories, float(total_cost(problem, weights, trajectories)), record)


def lifted_reference(
    problem: Problem,
    weights,
    trajectories: TrajectorySet,
    shape: CentralShape,
    settings: LiftedSettings | None = None,
    options: dict | None = None,
) -> tuple[float, LiftedSolution]:
    """IPOPT on the lifted NLP started at ``trajectories`` (the reference implementation).

    The items are those with margin at most ``screen_margin`` there, the directions their best
    separating ones, the multipliers those of the SCP's fine QP at that point (PIQP, not the lifted
    phase's own); IPOPT is warm-started from them with the lifted phase's own IPOPT options, or with
    ``options`` over them (``planners.solvers.settings.LIFTED_REFERENCE_OPTIONS``: a cold start).
    Returns the objective ``sum_i J_i`` at IPOPT's end point and IPOPT's solution."""
    settings = settings or LiftedSettings()
    lifted = CentralLifted(shape, settings)
    nlp, start, _ = lifted.restart_at(problem, weights, trajectories)
    solution = solve_lifted_ipopt(nlp, start, settings, options)
    end_point = TrajectorySet(*lifted.layout.split(solution.point.z))
    return float(total_cost(problem, weights, end_point)), solution
