"""Stage 1 by sequential convex programming: the same central problem as a sequence of QPs.

The separation constraints ``||p_i - p_j|| >= 2r + delta`` and ``||p_i - c_o|| >= rho_o + r + delta``
keep points outside convex discs. Linearizing the distance at the current iterate ``z^l``,

    h(z) = ||Delta(z)||  ->  h(z^l) + grad h(z^l)' (z - z^l) >= d,   i.e.  n^l' Delta(z) >= d,

gives the tangent halfspace of the disc with normal ``n^l = Delta(z^l) / ||Delta(z^l)||``: an
inner convex approximation of the feasible set (the convex-concave procedure). Each QP

    min  c J(z)   s.t.  dynamics, bounds, tangent halfspaces at z^l

therefore returns a trajectory that satisfies the *original* constraints, the cost decreases
monotonically from the first feasible iterate, and the fixed points are KKT points of the
Stage-1 NLP (Lipp and Boyd 2016; Morgan, Chung and Hadaegh 2014 use it for swarms).

With ``shape.inter_sample`` the sampled rows are replaced by inter-sample rows (see
:mod:`planners.stage1.nlp`): each interval's relative Bezier control points must lie beyond
``2r + delta`` along one direction, the best separating direction *at the iterate* (fixed per
QP, not linearized). Any fixed direction certifies the interval, so this is again an inner
approximation: the iterates stay continuous-time separated and the cost decreases; the fixed
points need not be KKT points of the NLP's form (whose direction is the curve's midpoint).

**Screening (check-and-add).** In a queue only neighbours come close, yet there are
``N(N-1)/2`` pairs at every step. Each QP carries only the rows of the items (pair or obstacle,
step; :mod:`planners.stage1.rows`) whose margin at ``z^l`` is at most ``screen_margin``; after the
QP every item's row (linearized at ``z^l``) is evaluated at the solution, the violated ones are
added and the QP is solved again. The accepted QP solution therefore satisfies *every* row of the
full QP, so it is the full QP's solution (optimal for a relaxation and feasible for the original)
and exactly as safe; the iterates are those of the unscreened SCP up to the QP tolerance.

**Extrapolation.** Where the cost is flat along a contact the tangent steps crawl (each can only
slide along the current normal). Any unit direction gives an inner approximation, so in the fine
phase a trial QP uses the directions at an extrapolated point and is kept only if it lowers the
cost (:class:`planners.solvers.settings.SCPSettings`).

The matrices are numeric (:mod:`planners.solvers.matrices`), the QPs solved by PIQP's own API
(:mod:`planners.solvers.piqp_sparse`). One solve's data is a :class:`_Run`, its iterate a :class:`_State`.

Over 350 lines: the loop, its named steps, the coarse-phase hook the lifted Stage 1 starts from
(:mod:`planners.stage1.fine`) and the two small state classes are one algorithm; split, each part
would import the others back.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from planners.problem import Problem
from planners.results import SolveRecord, Stage1Result, TrajectorySet
from planners.solvers.bounds import trajectory_bounds
from planners.solvers.layout import TrajectoryLayout
from planners.solvers.matrices import cost_matrices, dynamics_matrix
from planners.solvers.piqp_sparse import PiqpQP, QPSolution
from planners.solvers.settings import PIQP_REGULARIZATION_FLOOR, SCP_QP_MAX_ITER, SCP_TRIAL_MAX_ITER, SCPSettings
from planners.stage1.nlp import CentralShape, total_cost
from planners.stage1.rows import SeparationRows

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class _Step:
    """One accepted QP step: the new iterate, the largest slack it needs (0 unless elastic),
    PIQP's failure (or ""), and the QPs it took (check-and-add rounds)."""

    z: np.ndarray
    slack: float
    failure: str
    solves: int
    items: np.ndarray | None = None  # the items whose rows the last QP carried
    duals: np.ndarray | None = None  # their multipliers
    solution: QPSolution | None = None  # the last QP's (with its equality and bound multipliers)


@dataclass(frozen=True)
class CoarseEnd:
    """Where the coarse phase stopped (:meth:`CentralSCP.solve` with ``coarse_only``): the iterate
    ``z``, the cost scale ``c`` of the QPs, the items its last QP carried, their multipliers, that
    QP's solution (its equality and bound multipliers) and the QP data (``P`` as its upper triangle,
    ``q``, ``D``, ``b``, ``lbz``, ``ubz``)."""

    z: np.ndarray
    scale: float
    items: np.ndarray
    duals: np.ndarray
    solution: QPSolution
    data: dict


class CentralSCP:
    """Stage 1 as a sequence of convex QPs (PIQP), built once per :class:`CentralShape`."""

    def __init__(self, shape: CentralShape, settings: SCPSettings | None = None) -> None:
        self.shape = shape
        self.settings = settings = settings or SCPSettings()
        self.layout = TrajectoryLayout(shape.n_agents, shape.horizon)
        self.rows = SeparationRows(self.layout, shape.n_obstacles, shape.dt, shape.inter_sample, shape.moving)
        qp = {"max_iter": SCP_QP_MAX_ITER, "reg_lower_limit": PIQP_REGULARIZATION_FLOOR, "kkt": settings.kkt}
        self._coarse_qp = PiqpQP.scp(settings.coarse_eps, **qp)
        self._fine_qp = PiqpQP.scp(settings.fine_eps, **qp)
        self._elastic_qp = PiqpQP.scp(settings.coarse_eps, **qp)
        # an extrapolated step is only a trial: one that PIQP cannot solve quickly is dropped
        self._trial_qp = PiqpQP.scp(settings.fine_eps, **{**qp, "max_iter": SCP_TRIAL_MAX_ITER})
        self.qp_solves = 0  # QPs solved over the life of this solver (profiling)
        self.coarse_end: CoarseEnd | None = None  # set by a solve with coarse_only
        self._paused: tuple[_Run, _State, int] | None = None  # where it stopped, for resume()

    def _qp(
        self, qp: PiqpQP, data: dict, G: sp.csc_matrix, lower: np.ndarray, penalty: float | None
    ) -> tuple[np.ndarray, float, QPSolution]:
        """One QP with the rows ``G z >= lower``; with a ``penalty`` the elastic QP over ``[z; s]``

            min c J(z) + rho 1's   s.t.  D z = 0,  G z + s >= lower,  s >= 0, bounds on z

        Returns ``z``, the largest slack and PIQP's solution."""
        self.qp_solves += 1
        h_u = np.full(len(lower), np.inf)
        P, c, D, x_l, x_u = data["P"], data["q"], data["D"], data["lbz"], data["ubz"]
        n, m = len(c), G.shape[0]
        if penalty is not None:
            P = sp.block_diag([P, sp.csc_matrix((m, m))], format="csc")
            c = np.concatenate([c, np.full(m, penalty)])
            D = sp.hstack([D, sp.csc_matrix((D.shape[0], m))], format="csc")
            G = sp.hstack([G, sp.identity(m, format="csc")], format="csc")
            x_l, x_u = np.concatenate([x_l, np.zeros(m)]), np.concatenate([x_u, np.full(m, np.inf)])
        sol = qp.solve(P, c, D, data["b"], G, lower, h_u, x_l, x_u)
        slack = float(sol.x[n:].max(initial=0.0)) if sol.solved else np.inf
        return sol.x[:n], slack, sol

    def _step(self, problem, data, directions, required, active, qp: PiqpQP, penalty: float | None) -> _Step:
        """The QP at the current iterate with the rows of ``active`` (a mask, grown in place), and
        check-and-add: rows left out that the solution violates are added and the QP re-solved."""
        solves = 0
        while True:
            items = np.flatnonzero(active)
            G, lower = self.rows.rows(problem, items, directions, required)
            z, slack, sol = self._qp(qp, data, G, lower, penalty)
            solves += 1
            if not sol.solved:
                return _Step(z, np.inf, sol.status, solves)
            margins = self.rows.margins(self.rows.relative(problem, z), directions, required)
            missing = (margins < -self.settings.add_tol) & ~active
            if not missing.any():
                return _Step(z, slack, "", solves, items, sol.row_duals[: len(lower)], sol)
            active |= missing

    def _stationarity(self, problem, data, step: _Step, directions, required) -> float:
        """The NLP's KKT residual at ``step.z`` relative to the cost gradient, given the QP's KKT.

        The QP at ``z^l`` is solved, ``grad f(z) - G(n^l)'lambda - D'nu - (bound duals) = 0``, so
        the NLP's stationarity residual at ``z = z^{l+1}`` (rows with the directions ``n^{l+1}`` at
        ``z``) is ``(G(n^{l+1}) - G(n^l))' lambda``: zero exactly when the multiplied rows keep
        their directions, i.e. ``z`` is a fixed point."""
        new = self.rows.directions(self.rows.relative(problem, step.z))
        G_old, _ = self.rows.rows(problem, step.items, directions, required)
        G_new, _ = self.rows.rows(problem, step.items, new, required)
        residual = (G_new - G_old).T @ step.duals
        gradient = data["P"] @ step.z + data["P"].T @ step.z - data["P"].diagonal() * step.z + data["q"]
        return float(np.max(np.abs(residual)) / max(np.max(np.abs(gradient)), 1e-12))

    def _margins(self, problem: Problem, z: np.ndarray, required: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(directions, margins)`` of every item at ``z``: the full separation check."""
        relative = self.rows.relative(problem, z)
        directions = self.rows.directions(relative)
        return directions, self.rows.margins(relative, directions, required)

    def solve(
        self,
        problem: Problem,
        weights: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        guess: TrajectorySet,
        coarse_only: bool = False,
    ) -> Stage1Result:
        """Iterate QPs from ``guess`` until the cost and the step settle.

        With ``coarse_only`` it stops where the fine phase would start (status ``coarse_finished``,
        a success) and leaves that point in :attr:`coarse_end`; :meth:`resume` goes on from there.

        On success the converged iterate is returned. On failure (a QP fails, or the iteration
        limit) the *last feasible iterate* is returned (every separation row within
        ``feasibility_tol``), or the guess when none was, and the status says which, so that a
        fallback started from it stays in the same basin."""
        for solver in (self._coarse_qp, self._fine_qp, self._elastic_qp, self._trial_qp):
            solver.reset()  # a solve never depends on the solves before it (a shared MechanismCache)
        self.coarse_end = self._paused = None
        run = _Run.build(self, problem, weights, guess)
        state = _State(run.z0, self._coarse_qp, self.settings.extrapolation, self.settings.elastic_penalty)
        return self._iterate(run, state, 1, coarse_only)

    def resume(self) -> Stage1Result:
        """Go on from where the last ``coarse_only`` solve stopped to the SCP's own end: the iterates of
        one uninterrupted :meth:`solve` (its QPs are not used in between), without its coarse phase again."""
        if self._paused is None:
            raise RuntimeError("resume() needs a solve with coarse_only that stopped at the fine phase")
        (run, state, iteration), self._paused = self._paused, None
        return self._iterate(run, state, iteration + 1, False)

    def fine_qp_at(self, problem: Problem, weights, trajectories: TrajectorySet, screen_margin: float) -> CoarseEnd:
        """The fine QP at ``trajectories`` over the items with margin at most ``screen_margin`` (m) there,
        their best separating directions fixed, as a :class:`CoarseEnd` at ``trajectories`` (not at the
        QP's solution): the multipliers a lifted solve from that point starts with."""
        run = _Run.build(self, problem, weights, trajectories)
        z = self.layout.pack(trajectories.states, trajectories.controls)
        relative = self.rows.relative(problem, z)
        directions = self.rows.directions(relative)
        items = np.flatnonzero(self.rows.margins(relative, directions, run.required) <= screen_margin)
        G, lower = self.rows.rows(problem, items, directions, run.required)
        _, _, solution = self._qp(self._fine_qp, run.data, G, lower, None)
        return CoarseEnd(z, run.scale, items, solution.row_duals[: len(lower)], solution, run.data)

    def _iterate(self, run: _Run, state: _State, first: int, coarse_only: bool) -> Stage1Result:
        """The SCP loop from iteration ``first`` (docstring of :meth:`solve`)."""
        problem = run.problem
        started = time.perf_counter()
        status, success, iteration = "max_iterations", False, first - 1
        for iteration in range(first, self.settings.max_iterations + 1):
            directions, margins = self._margins(problem, state.z, run.required)
            if margins.min(initial=np.inf) >= -self.settings.feasibility_tol:
                state.feasible, state.feasible_iteration = state.z, iteration - 1
            active = margins <= self.settings.screen_margin
            if self._extrapolated(run, state, iteration):
                continue
            step, retried = self._plain_step(run, state, directions, active)
            if step.failure:
                if failure := self._elastic_or_give_up(run, state, step, directions, active, iteration):
                    status = failure
                    break
                continue
            if self._accepted_and_converged(run, state, step, directions, active, retried, iteration):
                status, success = "converged", True
                break
            if coarse_only and state.qp is self._fine_qp:
                self.coarse_end = CoarseEnd(state.z, run.scale, step.items, step.duals, step.solution, run.data)
                self._paused = (run, state, iteration)
                status, success = "coarse_finished", True
                break
        return self._result(run, state, status, success, iteration, time.perf_counter() - started)

    def _extrapolated(self, run: _Run, state: _State, iteration: int) -> bool:
        """The fine phase's trial step with the directions of ``z + beta (z - z_prev)``: taken (True)
        when its cost is below ``J(z)``, then ``beta`` doubles; else ``beta`` resets."""
        settings = self.settings
        if not (settings.extrapolation and state.previous is not None and state.feasible is state.z):
            return False
        if state.qp is not self._fine_qp:
            return False
        # an inner approximation for any unit directions: take them from z + beta (z - z_prev)
        ahead = self.rows.directions(self.rows.relative(run.problem, state.z + state.beta * (state.z - state.previous)))
        margins = self.rows.margins(self.rows.relative(run.problem, state.z), ahead, run.required)
        trial = self._step(
            run.problem, run.data, ahead, run.required, margins <= settings.screen_margin, self._trial_qp, None
        )
        trial_value = run.objective(trial.z) if not trial.failure else np.inf
        if trial_value < state.value:
            _log.debug("iteration %d: extrapolated step (beta %g) taken, J %.12f", iteration, state.beta, trial_value)
            state.previous, state.z, state.value = state.z, trial.z, trial_value
            state.beta = min(2 * state.beta, settings.extrapolation_max)
            return True
        _log.debug(
            "iteration %d: extrapolated step (beta %g) dropped, J %.12f %s",
            iteration,
            state.beta,
            trial_value,
            trial.failure,
        )
        state.beta = settings.extrapolation
        return False

    def _plain_step(self, run: _Run, state: _State, directions, active) -> tuple[_Step, bool]:
        """The QP of the current phase at the iterate (a coarse one within the trust region, when set);
        a fine QP that stalls is taken coarse (``True``: retried)."""
        radius = self.settings.coarse_trust_region
        data = run.within(state.z, radius) if state.qp is self._coarse_qp and np.isfinite(radius) else run.data
        step = self._step(run.problem, data, directions, run.required, active, state.qp, None)
        if not (step.failure and state.qp is self._fine_qp):
            return step, False
        retry = self._step(run.problem, run.data, directions, run.required, active, self._coarse_qp, None)
        failure = f"{step.failure}; coarse retry {retry.failure}" if retry.failure else ""
        state.coarse_retries += 1
        solves = step.solves + retry.solves
        return _Step(retry.z, retry.slack, failure, solves, retry.items, retry.duals, retry.solution), True

    def _elastic_or_give_up(self, run: _Run, state: _State, step: _Step, directions, active, iteration: int):
        """After a failed QP: at a feasible iterate give up (the status), else take the elastic
        step (""), or give up if that fails too."""
        if state.feasible is state.z:  # a feasible iterate: give up
            return f"qp_failed ({step.failure}) at iteration {iteration}"
        elastic = self._step(run.problem, run.data, directions, run.required, active, self._elastic_qp, state.penalty)
        if elastic.failure:
            return f"qp_failed ({step.failure}; elastic {elastic.failure}) at iteration {iteration}"
        state.elastic_steps += 1
        if elastic.slack > self.settings.feasibility_tol:
            state.penalty *= self.settings.elastic_growth
        state.z, state.value = elastic.z, run.objective(elastic.z)
        state.anchor, state.anchor_value = state.z, state.value
        return ""

    def _accepted_and_converged(
        self, run: _Run, state: _State, step: _Step, directions, active, retried: bool, iteration: int
    ) -> bool:
        """Take a solved plain step; switch to the fine phase when the coarse one settles; whether the
        stopping rule (:class:`SCPSettings`) holds."""
        settings = self.settings
        # progress since the last plain step (extrapolated steps in between count with it)
        new_value = run.objective(step.z)
        change = abs(state.anchor_value - new_value) / max(1.0, abs(new_value))
        moved = float(np.max(np.abs(step.z[run.positions] - state.anchor[run.positions])))
        state.previous, state.z, state.value = state.z, step.z, new_value
        state.anchor, state.anchor_value = state.z, state.value
        # the KKT test is for plain fine steps (a step retried coarse cannot converge anyway)
        fine = state.qp is self._fine_qp and not retried and step.items is not None
        kkt = self._stationarity(run.problem, run.data, step, directions, run.required) if fine else np.inf
        _log.debug(
            "iteration %d: %s step J %.12f change %.1e moved %.1e, %d QPs, %d of %d rows, kkt %.1e",
            *(iteration, "coarse" if state.qp is self._coarse_qp else "fine", new_value, change, moved),
            *(step.solves, active.sum(), active.size, kkt),
        )
        if state.qp is self._coarse_qp:
            if change <= settings.switch_rtol:
                state.qp = self._fine_qp
            return False
        return change <= settings.rtol and (moved <= settings.step_tol or kkt <= settings.kkt_tol) and not retried

    def _result(
        self, run: _Run, state: _State, status: str, success: bool, iterations: int, seconds: float
    ) -> Stage1Result:
        """The converged iterate, or the last feasible one (the guess when none was) with the status."""
        notes = [f"{state.elastic_steps} elastic QPs"] * bool(state.elastic_steps)
        notes += [f"{state.coarse_retries} fine QPs retried coarse"] * bool(state.coarse_retries)
        z = state.z
        if success:
            status += f" ({', '.join(notes)})" if notes else ""
        else:
            status += f"; {', '.join(notes)}" if notes else ""
            feasible, feasible_iteration = state.feasible, state.feasible_iteration
            if (
                feasible is not z
                and self._margins(run.problem, z, run.required)[1].min() >= -self.settings.feasibility_tol
            ):
                feasible, feasible_iteration = z, iterations  # the last QP's output (not checked in the loop)
            if feasible is None:
                z, status = run.z0, f"{status}; returned the guess (no feasible iterate)"
            else:
                z, status = feasible, f"{status}; returned last feasible iterate {feasible_iteration}"
        states, controls = self.layout.split(z)
        true_objective = total_cost(run.problem, run.weights, TrajectorySet(states, controls))
        record = SolveRecord("stage1", success, status, iterations, seconds)
        return Stage1Result(TrajectorySet(states, controls), float(true_objective), record)


@dataclass(frozen=True, eq=False)
class _Run:
    """The numbers one solve works with: the QP data of ``scale * J`` (``P``, ``q``), the dynamics
    ``D z = b``, the bounds, the margins ``d`` of every item and the clipped guess ``z0``."""

    problem: Problem
    weights: list
    data: dict
    required: np.ndarray
    scale: float
    z0: np.ndarray
    layout: TrajectoryLayout
    positions: np.ndarray  # the indices of every position in z

    @classmethod
    def build(cls, scp: CentralSCP, problem: Problem, weights, guess: TrajectorySet) -> _Run:
        layout = scp.layout
        lbz, ubz = trajectory_bounds(layout, problem.agents, problem.dynamics)
        z0 = np.clip(layout.pack(guess.states, guess.controls), lbz, ubz)
        scale = 1.0 / max(total_cost(problem, weights, guess), 1.0)  # the cost of order one at the start
        P, q = cost_matrices(layout, problem.agents, weights, scale)
        D = dynamics_matrix(layout, problem.dynamics)
        data = {"P": P, "q": q, "D": D, "b": np.zeros(D.shape[0]), "lbz": lbz, "ubz": ubz}
        positions = layout.state_index[..., :2].ravel()
        return cls(problem, weights, data, scp.rows.required(problem), scale, z0, layout, positions)

    def within(self, z: np.ndarray, radius: float) -> dict:
        """The QP data with every position held within ``radius`` (m, per axis) of its value in ``z``."""
        lbz, ubz = self.data["lbz"].copy(), self.data["ubz"].copy()
        p = self.positions
        lbz[p] = np.maximum(lbz[p], z[p] - radius)
        ubz[p] = np.minimum(ubz[p], z[p] + radius)
        return {**self.data, "lbz": lbz, "ubz": np.maximum(ubz, lbz)}

    def objective(self, z: np.ndarray) -> float:
        """``scale * sum_i J_i(z)``."""
        return self.scale * total_cost(self.problem, self.weights, TrajectorySet(*self.layout.split(z)))


@dataclass(eq=False)
class _State:
    """What changes from one SCP iteration to the next.

    ``z, value``: the iterate and its scaled cost; ``anchor``: the iterate after the last plain step
    (the stopping rule measures progress from it); ``previous``: the iterate before (the
    extrapolation's direction) and ``beta`` its factor; ``qp``: the phase's QP (coarse, then fine);
    ``penalty``: the elastic QPs' price of slack; ``feasible``: the last iterate found feasible and
    its iteration; the counts of fine QPs retried coarse and of elastic steps."""

    z: np.ndarray
    qp: PiqpQP
    beta: float
    penalty: float
    value: float = np.inf
    anchor_value: float = np.inf
    previous: np.ndarray | None = None
    feasible: np.ndarray | None = None
    feasible_iteration: int = -1
    coarse_retries: int = 0
    elastic_steps: int = 0

    def __post_init__(self) -> None:
        self.anchor = self.z
