"""P5: joint corridor allocation, one convex QP over all agents and one ``mu_ij,k`` per pair.

    min  c sum_i J_i(X_i, U_i; theta~_i) + w sum_{i<j,k} (mu_ij,k - 1/2)^2
    s.t. dynamics, bounds, starts and landing for every agent
         n_ij,k' p_i,k - d_ij,k mu_ij,k <= s_ij,k - r_c     (agent i's side of the split)
         n_ij,k' p_j,k - d_ij,k mu_ij,k >= s_ij,k + r_c     (agent j's side)
         obstacle rows of every agent;  r_c/d <= mu_ij,k <= 1 - r_c/d

With ``inter_sample=True`` both agents of every pair also keep the three Bezier control points
of each interval on their side of the moving split plane, and every agent its control points
outside the obstacles (the inter-sample rows of :mod:`planners.geometry.halfspaces`, one offset per
control point: a moving obstacle's differ).

It is the social optimum over the corridors of this Stage 1, so its reported social cost is
never above P4's (whose reconciled split is one feasible point). The tie-break ``w`` (tiny)
prefers the even split where the optimum leaves ``mu`` free.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import casadi as ca
import numpy as np

from planners.cost import trajectory_cost
from planners.geometry.halfspaces import Halfspaces
from planners.problem import Dynamics, Problem
from planners.results import SolveRecord, TrajectorySet
from planners.solvers.bounds import trajectory_bounds
from planners.solvers.casadi_qp import CasadiQP
from planners.solvers.layout import TrajectoryLayout
from planners.solvers.parameters import ParameterBlocks, weight_values
from planners.solvers.settings import QP_MAX_ITER
from planners.solvers.symbolic import bezier_points, dynamics_rows, select, trajectory_cost_expr


@dataclass(frozen=True)
class JointShape:
    n_agents: int
    horizon: int
    n_obstacles: int
    dt: float
    profile: str = "piqp_floor"  # a name of planners.solvers.settings.QP_PROFILES
    inter_sample: bool = False
    max_iter: int = QP_MAX_ITER


@dataclass(frozen=True, eq=False)
class JointSolution:
    trajectories: TrajectorySet
    mixing: np.ndarray  # (N, N, T+1), consistent split
    record: SolveRecord


def cost_scale(problem: Problem, weights, nominal: TrajectorySet) -> float:
    """``c`` of the joint QP's ``c sum_i J_i``: one over the reported social cost of ``nominal`` (at
    least one), so the QP's cost is of order one."""
    nominal_cost = sum(
        trajectory_cost(nominal.states[i], nominal.controls[i], a.goal, *weights[i])
        for i, a in enumerate(problem.agents)
    )
    return 1.0 / max(nominal_cost, 1.0)


class JointCorridorQP:
    """The P5 joint QP for one shape, built once."""

    def __init__(self, shape: JointShape) -> None:
        self.shape = shape
        n, T, n_o = shape.n_agents, shape.horizon, shape.n_obstacles
        self.pairs = list(combinations(range(n), 2))
        n_p = len(self.pairs)
        self.layout = TrajectoryLayout(n, T, extra_per_step=n_p)
        z = ca.SX.sym("z", self.layout.size)
        s_idx, u_idx, mu_idx = self.layout.state_index, self.layout.control_index, self.layout.extra_index
        n_i = T if shape.inter_sample else 0  # intervals with inter-sample rows
        # the parameters, in the order of p; each is ordered [pair q or (agent, obstacle)][step k][point m]
        self.parameters = blocks = ParameterBlocks()
        cost = 0
        for i in range(n):
            goal, Q, Qf, R = blocks.weights(f"a{i}_")
            cost += trajectory_cost_expr(z, s_idx[i], u_idx[i], goal, Q, Qf, R)
        normal = blocks.points("normal", 2, n_p * (T + 1))
        anchor = blocks.vector("anchor", n_p * (T + 1))  # s_ij = n_ij' p_i (nominal)
        gap = blocks.vector("gap", n_p * (T + 1))
        obs_normal = blocks.points("obstacle_normal", 2, n * n_o * (T + 1))
        obs_offset = blocks.vector("obstacle_offset", n * n_o * (T + 1))
        radius = blocks.vector("corridor_radius", 1)
        tie_break = blocks.vector("tie_break", 1)
        cost_scale = blocks.vector("cost_scale", 1)
        i_normal = blocks.points("interval_normal", 2, n_p * n_i)
        i_anchor = blocks.vector("interval_anchor", 3 * n_p * n_i)
        i_gap = blocks.vector("interval_gap", 3 * n_p * n_i)
        i_obs_normal = blocks.points("interval_obstacle_normal", 2, n * n_o * n_i)
        i_obs_offset = blocks.vector("interval_obstacle_offset", 3 * n * n_o * n_i)
        mu_all = select(z, mu_idx)
        objective = cost_scale * cost + (tie_break * ca.sumsqr(mu_all - 0.5) if n_p else 0)

        g = [dynamics_rows(z, s_idx[i], u_idx[i], Dynamics(dt=shape.dt)) for i in range(n)]
        lbg = [np.zeros(4 * T * n)]
        ubg = [np.zeros(4 * T * n)]
        rows, lo, hi = [], [], []
        for k in range(T + 1):
            for q, (i, j) in enumerate(self.pairs):
                col = q * (T + 1) + k
                mu = z[int(mu_idx[k, q])]
                split = anchor[col] + gap[col] * mu
                rows.append(ca.dot(normal[:, col], select(z, s_idx[i, k, :2])) - split + radius)  # <= 0
                lo.append(-np.inf)
                hi.append(0.0)
                rows.append(ca.dot(normal[:, col], select(z, s_idx[j, k, :2])) - split - radius)  # >= 0
                lo.append(0.0)
                hi.append(np.inf)
            for i in range(n):
                for o in range(n_o):
                    col = (i * n_o + o) * (T + 1) + k
                    rows.append(ca.dot(obs_normal[:, col], select(z, s_idx[i, k, :2])) - obs_offset[col])
                    lo.append(0.0)
                    hi.append(np.inf)
        for k in range(n_i):  # parameters are ordered [pair q][interval k][control point m]
            points = [bezier_points(z, s_idx[i], k, shape.dt) for i in range(n)]
            for q, (i, j) in enumerate(self.pairs):
                col = q * T + k
                mu = z[int(mu_idx[k, q])]
                for m in range(3):
                    split = i_anchor[3 * col + m] + i_gap[3 * col + m] * mu
                    rows.append(ca.dot(i_normal[:, col], points[i][m]) - split + radius)  # <= 0
                    lo.append(-np.inf)
                    hi.append(0.0)
                    rows.append(ca.dot(i_normal[:, col], points[j][m]) - split - radius)  # >= 0
                    lo.append(0.0)
                    hi.append(np.inf)
            for i in range(n):
                for o in range(n_o):
                    col = (i * n_o + o) * T + k
                    for m in range(3):
                        rows.append(ca.dot(i_obs_normal[:, col], points[i][m]) - i_obs_offset[3 * col + m])
                        lo.append(0.0)
                        hi.append(np.inf)
        g += rows
        lbg, ubg = np.concatenate(lbg + [np.array(lo)]), np.concatenate(ubg + [np.array(hi)])
        prob = {"x": z, "p": blocks.vector_symbol, "f": objective, "g": ca.vertcat(*g)}
        self._qp = CasadiQP("joint_qp", prob, lbg, ubg, shape.profile, shape.max_iter)

    def solve(
        self,
        problem: Problem,
        weights: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        halfspaces: Halfspaces,
        nominal: TrajectorySet,
        bounded: bool,
        tie_break: float,
    ) -> JointSolution:
        """The joint QP of ``problem`` with ``weights`` in the corridors of ``halfspaces`` around
        ``nominal`` (its start), the mixing bounded (``bounded``, :meth:`Halfspaces.mixing_bounds`)
        and the even-split tie-break ``tie_break`` (``MechanismOptions.tie_break``)."""
        T = self.shape.horizon
        lbz, ubz = trajectory_bounds(self.layout, problem.agents, problem.dynamics)
        low, high = halfspaces.mixing_bounds(bounded)
        mu_idx = self.layout.extra_index
        for q, (i, j) in enumerate(self.pairs):
            lbz[mu_idx[:, q]] = low[i, j]
            ubz[mu_idx[:, q]] = high[i, j]
        mu_guess = np.stack([0.5 * (low[i, j] + high[i, j]) for i, j in self.pairs], axis=1) if self.pairs else None
        z0 = np.clip(self.layout.pack(nominal.states, nominal.controls, mu_guess), lbz, ubz)
        n_mu = max(len(self.pairs) * (T + 1), 1)
        values = {
            **{
                k: v
                for i, a in enumerate(problem.agents)
                for k, v in weight_values(f"a{i}_", a.goal, weights[i]).items()
            },
            **self._pair_values(halfspaces, ("normal", "anchor", "gap")),
            "obstacle_normal": halfspaces.obstacle_normal,
            "obstacle_offset": halfspaces.obstacle_offset,
            "corridor_radius": halfspaces.radius,
            "tie_break": tie_break / n_mu,
            "cost_scale": cost_scale(problem, weights, nominal),
        }
        if self.shape.inter_sample:
            if not halfspaces.inter_sample:
                raise ValueError("this joint QP has inter-sample rows: the halfspaces need nominal states")
            values.update(self._pair_values(halfspaces, ("interval_normal", "interval_anchor", "interval_gap")))
            values["interval_obstacle_normal"] = halfspaces.interval_obstacle_normal
            values["interval_obstacle_offset"] = halfspaces.interval_obstacle_offset
        params = self.parameters.pack(values)
        z, record = self._qp.solve("joint", z0, params, lbz, ubz)
        states, controls = self.layout.split(z)
        n = self.shape.n_agents
        mixing = np.zeros((n, n, T + 1))
        extras = self.layout.extras(z)
        for q, (i, j) in enumerate(self.pairs):
            mixing[i, j] = extras[:, q]
            mixing[j, i] = 1.0 - extras[:, q]
        return JointSolution(TrajectorySet(states, controls), mixing, record)

    def _pair_values(self, halfspaces: Halfspaces, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """``{name: halfspaces.<name>[i, j] stacked over the pairs}`` (the pair blocks' values)."""
        if not self.pairs:
            return {}
        return {name: np.stack([getattr(halfspaces, name)[i, j] for i, j in self.pairs]) for name in names}
