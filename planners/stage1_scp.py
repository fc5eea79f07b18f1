"""Stage 1 by sequential convex programming: the same central problem as a sequence of QPs.

The separation constraints ``||p_i - p_j|| >= 2r + delta`` and ``||p_i - c_o|| >= rho_o + r + delta``
keep points outside convex discs. Linearizing the distance at the current iterate ``z^l``,

    h(z) = ||Delta(z)||  ->  h(z^l) + grad h(z^l)' (z - z^l) >= d,   i.e.  n^l' Delta(z) >= d,

gives the tangent halfspace of the disc with normal ``n^l = Delta(z^l) / ||Delta(z^l)||``: an
inner convex approximation of the feasible set (the convex-concave procedure). Each QP

    min  c J(z)   s.t.  dynamics, bounds, tangent halfspaces at z^l

therefore returns a trajectory that satisfies the *original* constraints, the cost decreases
monotonically from the first feasible iterate, and the fixed points are KKT points of the
Stage-1 NLP (Lipp and Boyd 2016; Morgan, Chung and Hadaegh 2014 use it for swarms). Every
QP has the same sparsity, so one PIQP solver is built per shape and the matrices are passed
per call. Same interface as :class:`planners.stage1.CentralNLP`.

With ``shape.inter_sample`` the sampled rows are replaced by inter-sample rows (see
:mod:`planners.stage1`): each interval's relative Bezier control points must lie beyond
``2r + delta`` along one direction, the best separating direction *at the iterate* (fixed per
QP, not linearized). Any fixed direction certifies the interval, so this is again an inner
approximation: the iterates stay continuous-time separated and the cost decreases; the fixed
points need not be KKT points of the NLP's form (whose direction is the curve's midpoint).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planners.layout import TrajectoryLayout
from planners.problem import Dynamics, Problem
from planners.results import SolveRecord, Stage1Result, TrajectorySet
from planners.safety import bezier_control_points, separating_direction
from planners.stage1 import CentralShape, CentralSymbols, central_start, total_cost
from planners.symbolic import (
    bezier_points,
    dynamics_rows,
    select,
)


def qp_status(qp: ca.Function) -> str:
    """PIQP's return status of the last call of ``qp``."""
    return str(qp.stats().get("return_status", "unknown"))


def qp_failure(qp: ca.Function, x: np.ndarray) -> str:
    """Why the last call of ``qp`` (returning ``x``) is unusable, or "" when it solved."""
    return "" if qp.stats().get("success", False) and np.all(np.isfinite(x)) else qp_status(qp)


def _piqp_options(eps: float) -> dict:
    # regularization floor 1e-8 instead of PIQP's 1e-10: the separation rows of consecutive steps
    # are nearly parallel and a x100 report scales the Hessian unevenly, and with the default floor
    # the KKT factorization stalls to the iteration limit (measured: paper-scaling N = 4 truthful
    # and N = 5 with the nominal misreport fail at the first QP or hit the SCP limit; with 1e-8
    # they converge, and the Monte Carlo cases need fewer PIQP iterations; 1e-7 fails more often)
    piqp = {"verbose": False, "eps_abs": eps, "eps_rel": eps / 10, "max_iter": 500, "reg_lower_limit": 1e-8}
    return {"error_on_fail": False, "print_time": False, "piqp": piqp}


#: tiny regularization inside the distance, so its gradient exists at coincident points
_DISTANCE_EPS = 1e-12


@dataclass(frozen=True)
class SCPSettings:
    """Stopping rule: ``|J^l - J^{l+1}| <= rtol max(1, |J^l|)`` and every position moved less than
    ``step_tol`` (m). The cost is flat along some control directions, so controls are not compared.

    Early QPs are solved to ``coarse_eps`` until the cost changes by less than ``switch_rtol``;
    the rest (and the returned solution) to ``fine_eps``.

    A fine QP that fails is retried coarse (the step counts, but convergence is only declared on
    a fine step). A QP that fails at an iterate violating a separation row (an infeasible guess)
    is retried *elastic*: each separation row gets a slack ``s >= 0`` priced ``elastic_penalty``
    per metre in the normalized cost (``c J(z) + rho 1's``), so it is always feasible; ``rho``
    grows by ``elastic_growth`` after each elastic QP that still needs slack. A step whose slack
    is zero lands on a feasible iterate (the tangent rows are an inner approximation).
    """

    max_iterations: int = 40
    rtol: float = 1e-7
    step_tol: float = 1e-2
    coarse_eps: float = 1e-5
    fine_eps: float = 1e-9
    switch_rtol: float = 1e-4
    elastic_penalty: float = 1e2
    elastic_growth: float = 10.0
    feasibility_tol: float = 1e-4  # m: well inside the margin delta, above the coarse QP residuals


class CentralSCP:
    """Stage 1 as a sequence of convex QPs (PIQP), built once per :class:`CentralShape`."""

    def __init__(self, shape: CentralShape, settings: SCPSettings | None = None) -> None:
        self.shape = shape
        self.settings = settings = settings or SCPSettings()
        n, T = shape.n_agents, shape.horizon
        self.layout = TrajectoryLayout(n, T)
        sym = CentralSymbols.build(self.layout, shape.n_obstacles)
        z, params, centers, clearances, pair_distance = (
            sym.z,
            sym.params,
            sym.centers,
            sym.clearances,
            sym.pair_distance,
        )
        s_idx, u_idx = self.layout.state_index, self.layout.control_index
        f = sym.cost_scale * sym.cost

        dynamics = ca.vertcat(*[dynamics_rows(z, s_idx[i], u_idx[i], Dynamics(dt=shape.dt)) for i in range(n)])
        self._n_dynamics = dynamics.shape[0]
        z_lin = ca.SX.sym("z_lin", self.layout.size)  # the linearization point z^l
        H, grad = ca.hessian(f, z)  # f is quadratic: f(z) = z'Hz/2 + q'z + const
        q = ca.substitute(grad - H @ z, z, ca.DM.zeros(z.shape))
        n_curves = T * (n * (n - 1) // 2 + n * shape.n_obstacles) if shape.inter_sample else 0
        self._directions_sym = ca.SX.sym("directions", 2, n_curves)
        if shape.inter_sample:
            jac_rows, lower = self._interval_rows(z, centers, clearances, pair_distance)
        else:
            distance, required = [], []  # h(z) and the distance d it must keep
            for k in range(1, T + 1):
                p = [select(z, s_idx[i, k, :2]) for i in range(n)]
                for i in range(n):
                    for j in range(i + 1, n):
                        distance.append(ca.sqrt(ca.sumsqr(p[i] - p[j]) + _DISTANCE_EPS))
                        required.append(pair_distance)
                    for o in range(shape.n_obstacles):
                        distance.append(ca.sqrt(ca.sumsqr(p[i] - centers[:, o]) + _DISTANCE_EPS))
                        required.append(clearances[o])
            h, d = ca.vertcat(*distance), ca.vertcat(*required)
            jac_rows = ca.jacobian(h, z)
            # tangent halfspaces: h(z^l) + J(z^l)(z - z^l) >= d   <=>   J(z^l) z >= d - h(z^l) + J(z^l) z^l
            lower = ca.substitute(d - h + jac_rows @ z, z, z_lin)
        A = ca.vertcat(ca.jacobian(dynamics, z), jac_rows)
        A_lin = ca.substitute(A, z, z_lin)
        inputs = [z_lin, params, self._directions_sym]
        self._qp_data = ca.Function("stage1_qp_data", inputs, [ca.densify(q), A_lin, lower])
        self._hessian = ca.Function("stage1_hessian", [params], [H])
        self._objective = ca.Function("stage1_objective", [z, params], [f])
        sparsity = {"h": H.sparsity(), "a": A.sparsity()}
        coarse, fine = (_piqp_options(eps) for eps in (settings.coarse_eps, settings.fine_eps))
        self._coarse_qp = ca.conic("stage1_qp_coarse", "piqp", sparsity, coarse)
        self._fine_qp = ca.conic("stage1_qp_fine", "piqp", sparsity, fine)
        self._n_rows = A.shape[0]
        # the elastic QP over [z; s]: A_el = [[A_dyn, 0], [A_sep, I]], H_el = blkdiag(H, 0)
        n_sep = self._n_rows - self._n_dynamics
        self._slack_columns = ca.vertcat(ca.DM(self._n_dynamics, n_sep), ca.DM.eye(n_sep))
        self._slack_hessian = ca.DM(n_sep, n_sep)
        elastic = {
            "h": ca.diagcat(H, self._slack_hessian).sparsity(),
            "a": ca.horzcat(A, self._slack_columns).sparsity(),
        }
        self._elastic_qp = ca.conic("stage1_qp_elastic", "piqp", elastic, coarse)

    def _interval_rows(self, z, centers, clearances, pair_distance) -> tuple[ca.SX, ca.SX]:
        """Inter-sample rows with the separating directions fixed per iterate (a parameter).

        For each relative curve (pair, or agent minus obstacle centre) on interval ``k`` with
        control points ``Q^m(z)`` and the direction ``n^l`` given for the iterate ``z^l``, the rows
        ``n^l' Q^m(z) >= distance`` are linear in ``z`` and a *restriction* of continuous-time
        separation (any fixed direction certifies the interval). ``n^l`` is the best separating
        direction of ``Q^m(z^l)`` (:func:`planners.safety.separating_direction`, computed in
        :meth:`_directions`): if ``z^l`` is separated with margin by any direction, it is by
        ``n^l``, so ``z^l`` is feasible for the next QP, every iterate is continuous-time separated
        and the cost decreases from the first separated iterate, as with the tangent halfspaces.
        Returns the row Jacobian (a function of the directions) and the lower bounds.
        """
        n, T, dt = self.shape.n_agents, self.shape.horizon, self.shape.dt
        s_idx = self.layout.state_index

        rows, entries = [], []  # entries: (k, i, j, -1) for a pair, (k, i, -1, o) for an obstacle
        for k in range(T):
            now = [bezier_points(z, s_idx[i], k, dt) for i in range(n)]
            for i in range(n):
                for j in range(i + 1, n):
                    normal = self._directions_sym[:, len(entries)]
                    entries.append((k, i, j, -1))
                    rows += [ca.dot(normal, b - a) - pair_distance for a, b in zip(now[i], now[j], strict=True)]
                for o in range(self.shape.n_obstacles):
                    normal = self._directions_sym[:, len(entries)]
                    entries.append((k, i, -1, o))
                    rows += [ca.dot(normal, p - centers[:, o]) - clearances[o] for p in now[i]]
        self._entries = np.array(entries, dtype=int).reshape(-1, 4)
        rows = ca.vertcat(*rows)  # affine in z: J(n) z + c(n) >= 0
        return ca.jacobian(rows, z), -ca.substitute(rows, z, ca.DM.zeros(z.shape))

    def _directions(self, problem: Problem, z: np.ndarray) -> np.ndarray:
        """``(2, n_curves)``: the best separating direction of every relative curve at ``z``."""
        if not self.shape.inter_sample:
            return np.zeros((2, 0))
        states, _ = self.layout.split(z)
        ctrl = bezier_control_points(states, self.shape.dt)  # (N, T, 3, 2)
        k, i, j, o = self._entries.T
        pair = j >= 0
        relative = np.empty((len(k), 3, 2))
        relative[pair] = ctrl[j[pair], k[pair]] - ctrl[i[pair], k[pair]]
        if (~pair).any():
            centers = np.array([obs.center for obs in problem.obstacles])
            relative[~pair] = ctrl[i[~pair], k[~pair]] - centers[o[~pair]][:, None, :]
        return separating_direction(relative).T

    def _elastic_step(self, z, hessian, q, A, lower, upper, lbz, ubz, violation, penalty):
        """One elastic QP ``min c J(z) + rho 1's  s.t.  A_dyn z = 0, A_sep z + s >= lower, s >= 0``.

        Returns the new ``z``, the largest slack it still needs and a failure message (or "")."""
        n_sep = len(violation)
        sol = self._elastic_qp(
            h=ca.diagcat(hessian, self._slack_hessian),
            g=np.concatenate([np.asarray(q).ravel(), np.full(n_sep, penalty)]),
            a=ca.horzcat(A, self._slack_columns),
            lba=lower,
            uba=upper,
            lbx=np.concatenate([lbz, np.zeros(n_sep)]),
            ubx=np.concatenate([ubz, np.full(n_sep, np.inf)]),
            x0=np.concatenate([z, violation]),
        )
        x = np.asarray(sol["x"]).ravel()
        if failure := qp_failure(self._elastic_qp, x):
            return z, np.inf, failure
        return x[: len(z)], float(x[len(z) :].max(initial=0.0)), ""

    def _violation(self, problem: Problem, params: np.ndarray, z: np.ndarray) -> float:
        """The largest separation-row violation ``max(d - h(z), 0)`` at ``z`` (m)."""
        _, A, lower = self._qp_data(z, params, self._directions(problem, z))
        rows = np.asarray(A @ ca.DM(z)).ravel()[self._n_dynamics :]
        return float(np.max(np.asarray(lower).ravel() - rows, initial=0.0))

    def _last_feasible(self, problem, params, z, iterations, feasible, feasible_iteration, z0, status):
        """``(z, status)`` to return from a failed solve: the last feasible iterate (iteration 0 is the
        guess), else the guess ``z0``."""
        if feasible is not z and self._violation(problem, params, z) <= self.settings.feasibility_tol:
            feasible, feasible_iteration = z, iterations  # the last QP's output (not checked in the loop)
        if feasible is None:
            return z0, f"{status}; returned the guess (no feasible iterate)"
        return feasible, f"{status}; returned last feasible iterate {feasible_iteration}"

    def solve(
        self,
        problem: Problem,
        weights: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        guess: TrajectorySet,
    ) -> Stage1Result:
        """Iterate QPs from ``guess`` until the cost and the step settle.

        On success the converged iterate is returned. On failure (a QP fails, or the iteration
        limit) the *last feasible iterate* is returned (every separation row within
        ``feasibility_tol``), or the guess when none was, and the status says which, so that a
        fallback started from it stays in the same basin."""
        lbz, ubz, z0, params = central_start(self.layout, problem, weights, guess)
        z = z0
        feasible, feasible_iteration = None, -1  # the last iterate found feasible, and its iteration
        hessian = self._hessian(params)
        upper = np.concatenate([np.zeros(self._n_dynamics), np.full(self._n_rows - self._n_dynamics, np.inf)])
        settings = self.settings
        started = time.perf_counter()
        objective, status, success, iterations = np.inf, "max_iterations", False, 0
        qp = self._coarse_qp
        positions = self.layout.state_index[..., :2].ravel()
        penalty, coarse_steps, elastic_steps = settings.elastic_penalty, 0, 0
        for iterations in range(1, settings.max_iterations + 1):
            q, A, lower = self._qp_data(z, params, self._directions(problem, z))
            lower = np.concatenate([np.zeros(self._n_dynamics), np.asarray(lower).ravel()])
            # rows linearized at z evaluate exactly at z: A z - lower = h(z) - d on the separation rows
            violation = np.maximum(lower - np.asarray(A @ ca.DM(z)).ravel(), 0.0)[self._n_dynamics :]
            if violation.max(initial=0.0) <= settings.feasibility_tol:
                feasible, feasible_iteration = z, iterations - 1
            sol = qp(h=hessian, g=q, a=A, lba=lower, uba=upper, lbx=lbz, ubx=ubz, x0=z)
            z_new, retried = np.asarray(sol["x"]).ravel(), False
            failure = qp_failure(qp, z_new)
            if failure and qp is self._fine_qp:  # a fine QP that stalls: take this step coarse
                sol = self._coarse_qp(h=hessian, g=q, a=A, lba=lower, uba=upper, lbx=lbz, ubx=ubz, x0=z)
                z_new = np.asarray(sol["x"]).ravel()
                coarse_failure = qp_failure(self._coarse_qp, z_new)
                failure = f"{failure}; coarse retry {coarse_failure}" if coarse_failure else ""
                coarse_steps, retried = coarse_steps + 1, True
            if failure:
                if violation.max(initial=0.0) <= settings.feasibility_tol:  # a feasible iterate: give up
                    status = f"qp_failed ({failure}) at iteration {iterations}"
                    break
                z_new, slack, elastic_failure = self._elastic_step(
                    z, hessian, q, A, lower, upper, lbz, ubz, violation, penalty
                )
                if elastic_failure:
                    status = f"qp_failed ({failure}; elastic {elastic_failure}) at iteration {iterations}"
                    break
                elastic_steps += 1
                if slack > settings.feasibility_tol:
                    penalty *= settings.elastic_growth
                z, objective = z_new, float(self._objective(z_new, params))
                continue
            new_objective = float(self._objective(z_new, params))
            change = abs(objective - new_objective) / max(1.0, abs(new_objective))
            step = float(np.max(np.abs(z_new[positions] - z[positions])))
            z, objective = z_new, new_objective
            if qp is self._coarse_qp:
                if change <= settings.switch_rtol:
                    qp = self._fine_qp
                continue
            if change <= settings.rtol and step <= settings.step_tol and not retried:
                notes = [f"{elastic_steps} elastic QPs"] * bool(elastic_steps)
                notes += [f"{coarse_steps} fine QPs retried coarse"] * bool(coarse_steps)
                status, success = "converged" + (f" ({', '.join(notes)})" if notes else ""), True
                break
        if not success:
            z, status = self._last_feasible(problem, params, z, iterations, feasible, feasible_iteration, z0, status)
        seconds = time.perf_counter() - started
        states, controls = self.layout.split(z)
        true_objective = total_cost(problem, weights, TrajectorySet(states, controls))
        record = SolveRecord("stage1", success, status, iterations, seconds)
        return Stage1Result(TrajectorySet(states, controls), float(true_objective), record)
