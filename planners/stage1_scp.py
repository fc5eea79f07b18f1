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
``2r + delta`` along the direction of the curve's midpoint *at the iterate* (frozen, not
linearized). Any fixed direction certifies the interval, so this is again an inner
approximation and the iterates stay feasible; the fixed points satisfy the inter-sample rows but
need not be KKT points of the NLP's form (which also optimizes the direction).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planners.layout import TrajectoryLayout
from planners.problem import Dynamics, Problem
from planners.results import SolveRecord, Stage1Result, TrajectorySet
from planners.stage1 import CentralShape, CentralSymbols, central_start, total_cost
from planners.symbolic import (
    dynamics_rows,
    select,
)


def _piqp_options(eps: float, inter_sample: bool = False) -> dict:
    piqp = {"verbose": False, "eps_abs": eps, "eps_rel": eps / 10, "max_iter": 500}
    if inter_sample:
        # the inter-sample rows of consecutive intervals are nearly parallel (a slow agent's three
        # control points almost coincide): with PIQP's default regularization floor (1e-10) its
        # KKT factorization stalls to the iteration limit on the nominal and Monte Carlo cases;
        # 1e-8 solves them in a few dozen iterations (measured on paper-nominal, montecarlo 0-2)
        piqp["reg_lower_limit"] = 1e-8
    return {"error_on_fail": False, "print_time": False, "piqp": piqp}


#: tiny regularization inside the distance, so its gradient exists at coincident points
_DISTANCE_EPS = 1e-12


@dataclass(frozen=True)
class SCPSettings:
    """Stopping rule: ``|J^l - J^{l+1}| <= rtol max(1, |J^l|)`` and every position moved less than
    ``step_tol`` (m). The cost is flat along some control directions, so controls are not compared.

    Early QPs are solved to ``coarse_eps`` until the cost changes by less than ``switch_rtol``;
    the rest (and the returned solution) to ``fine_eps``.
    """

    max_iterations: int = 40
    rtol: float = 1e-7
    step_tol: float = 1e-2
    coarse_eps: float = 1e-5
    fine_eps: float = 1e-9
    switch_rtol: float = 1e-4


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
        if shape.inter_sample:
            jac_rows, lower = self._interval_rows(z, z_lin, centers, clearances, pair_distance)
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
        self._qp_data = ca.Function("stage1_qp_data", [z_lin, params], [ca.densify(q), A_lin, lower])
        self._hessian = ca.Function("stage1_hessian", [params], [H])
        self._objective = ca.Function("stage1_objective", [z, params], [f])
        sparsity = {"h": H.sparsity(), "a": A.sparsity()}
        coarse, fine = (_piqp_options(eps, shape.inter_sample) for eps in (settings.coarse_eps, settings.fine_eps))
        self._coarse_qp = ca.conic("stage1_qp_coarse", "piqp", sparsity, coarse)
        self._fine_qp = ca.conic("stage1_qp_fine", "piqp", sparsity, fine)
        self._n_rows = A.shape[0]

    def _interval_rows(self, z, z_lin, centers, clearances, pair_distance) -> tuple[ca.SX, ca.SX]:
        """Inter-sample rows with the separating directions frozen at the iterate ``z^l``.

        For each relative curve (pair, or agent minus obstacle centre) on interval ``k`` with
        control points ``Q^m(z)``, ``n^l = w(z^l) / ||w(z^l)||`` (``w`` the curve's midpoint) and
        the rows ``n^l' Q^m(z) >= distance``: linear in ``z``, and a *restriction* of the NLP's
        inter-sample rows (any fixed direction certifies the interval), satisfied by ``z^l``
        itself whenever ``z^l`` satisfies the NLP's rows. So, as with the tangent halfspaces,
        every iterate is feasible for the original problem and the cost decreases from the
        first feasible one. Returns the row Jacobian (a function of ``z^l``) and the lower bounds.
        """
        n, T, dt = self.shape.n_agents, self.shape.horizon, self.shape.dt
        s_idx = self.layout.state_index

        def points(vector, i, k):
            x_k = select(vector, s_idx[i, k])
            return [x_k[:2], x_k[:2] + 0.5 * dt * x_k[2:], select(vector, s_idx[i, k + 1, :2])]

        def direction(curve):
            mid = (curve[0] + 2 * curve[1] + curve[2]) / 4
            return mid / ca.sqrt(ca.sumsqr(mid) + _DISTANCE_EPS)

        rows = []
        for k in range(T):
            now = [points(z, i, k) for i in range(n)]
            lin = [points(z_lin, i, k) for i in range(n)]
            for i in range(n):
                for j in range(i + 1, n):
                    normal = direction([b - a for a, b in zip(lin[i], lin[j], strict=True)])
                    rows += [ca.dot(normal, b - a) - pair_distance for a, b in zip(now[i], now[j], strict=True)]
                for o in range(self.shape.n_obstacles):
                    normal = direction([p - centers[:, o] for p in lin[i]])
                    rows += [ca.dot(normal, p - centers[:, o]) - clearances[o] for p in now[i]]
        rows = ca.vertcat(*rows)  # affine in z: J(z^l) z + c(z^l) >= 0
        return ca.jacobian(rows, z), -ca.substitute(rows, z, ca.DM.zeros(z.shape))

    def solve(
        self,
        problem: Problem,
        weights: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        guess: TrajectorySet,
    ) -> Stage1Result:
        """Iterate QPs from ``guess`` until the cost and the step settle."""
        lbz, ubz, z, params = central_start(self.layout, problem, weights, guess)
        hessian = self._hessian(params)
        upper = np.concatenate([np.zeros(self._n_dynamics), np.full(self._n_rows - self._n_dynamics, np.inf)])
        settings = self.settings
        started = time.perf_counter()
        objective, status, success, iterations = np.inf, "max_iterations", False, 0
        qp = self._coarse_qp
        positions = self.layout.state_index[..., :2].ravel()
        for iterations in range(1, settings.max_iterations + 1):
            q, A, lower = self._qp_data(z, params)
            lower = np.concatenate([np.zeros(self._n_dynamics), np.asarray(lower).ravel()])
            sol = qp(h=hessian, g=q, a=A, lba=lower, uba=upper, lbx=lbz, ubx=ubz, x0=z)
            z_new = np.asarray(sol["x"]).ravel()
            if not qp.stats().get("success", False) or not np.all(np.isfinite(z_new)):
                status = f"qp_failed ({qp.stats().get('return_status', 'unknown')}) at iteration {iterations}"
                break
            new_objective = float(self._objective(z_new, params))
            change = abs(objective - new_objective) / max(1.0, abs(new_objective))
            step = float(np.max(np.abs(z_new[positions] - z[positions])))
            z, objective = z_new, new_objective
            if qp is self._coarse_qp:
                if change <= settings.switch_rtol:
                    qp = self._fine_qp
                continue
            if change <= settings.rtol and step <= settings.step_tol:
                status, success = "converged", True
                break
        seconds = time.perf_counter() - started
        states, controls = self.layout.split(z)
        true_objective = total_cost(problem, weights, TrajectorySet(states, controls))
        record = SolveRecord("stage1", success, status, iterations, seconds)
        return Stage1Result(TrajectorySet(states, controls), float(true_objective), record)
