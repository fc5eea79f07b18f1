"""The agent-level corridor QP, used in Stage 2, the final re-solve and the execution.

For agent ``a`` with (reported or true) weights and mixing variables ``mu_ab,k``:

    min  c J_a(X, U) + w sum_{b,k} mu_ab,k
    s.t. x_{k+1} = A x_k + B u_k, bounds, x_0 = x0, x_{k>=L} = goal
         n_ab,k' p_k - d_ab,k mu_ab,k <= s_ab,k - r_c      (pairwise rows, b != a)
         m_ao,k' p_k >= m_ao,k' c_o + rho_o + r_c          (obstacle rows)
         mu_lo <= mu_ab,k <= mu_hi

With ``inter_sample=True`` (``MechanismOptions.inter_sample_safety``) every interval ``k < T``
adds, for the Bezier control points ``P^0 = p_k, P^1 = p_k + dt/2 v_k, P^2 = p_{k+1}``,

         n~_ab,k' P^m - g^m_ab,k mu_ab,k <= s^m_ab,k - r_c     (m = 0, 1, 2, b != a)
         m~_ao,k' P^m >= o^m_ao,k          (o^m = m~' c_o + rho_o + r_c; per control point
                                             for a moving obstacle, :mod:`planners.geometry.halfspaces`)

with the inter-sample directions, anchors and gaps of :mod:`planners.geometry.halfspaces`: the whole
curve of each interval stays on agent ``a``'s side of a split plane that moves with the nominal
pair, so the corridors are disjoint in continuous time.

``c`` scales the cost to order one; ``w`` is the Stage-2 tie-break (claim the least space that
attains the optimum). In the final re-solve and the execution ``mu`` is fixed
(``CorridorShape.fixed_mixing``): it is then a parameter, not a variable held by equal bounds,
so the rows read ``n_ab,k' p_k <= s_ab,k - r_c + d_ab,k mu_ab,k`` (PIQP's interior point stalled
to its iteration limit on variables with ``mu_lo = mu_hi``, e.g. an execution QP of P6 beside a
x100 report). One solver per shape ``(T, n_others, n_obstacles, dt, profile, ...)``; all data
are parameters or bounds. Solved with a QP profile of :mod:`planners.solvers.settings`: PIQP (sparse
interior point, the default, and its retries) or IPOPT (the straightforward reference, several times
slower; timings in docs/performance.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from planners.cost import trajectory_cost
from planners.geometry.halfspaces import Halfspaces
from planners.problem import AgentSpec, Dynamics
from planners.results import AgentPlan
from planners.solvers.bounds import trajectory_bounds
from planners.solvers.casadi_qp import CasadiQP
from planners.solvers.layout import TrajectoryLayout
from planners.solvers.parameters import ParameterBlocks, weight_values
from planners.solvers.settings import QP_MAX_ITER
from planners.solvers.symbolic import bezier_points, dynamics_rows, select, trajectory_cost_expr


@dataclass(frozen=True)
class CorridorShape:
    horizon: int
    n_others: int
    n_obstacles: int
    dt: float
    profile: str = "piqp"  # a name of planners.solvers.settings.QP_PROFILES
    inter_sample: bool = False
    max_iter: int = QP_MAX_ITER
    fixed_mixing: bool = False  # mu a parameter (final re-solve, execution), not a variable


@dataclass(frozen=True, eq=False)
class CorridorData:
    """Agent ``a``'s rows taken from a :class:`Halfspaces` library (the QP's parameters)."""

    normal: np.ndarray  # (n_others, T+1, 2)
    offset: np.ndarray  # (n_others, T+1), s_ab - r_c
    gap: np.ndarray  # (n_others, T+1)
    obstacle_normal: np.ndarray  # (n_obs, T+1, 2)
    obstacle_offset: np.ndarray  # (n_obs, T+1)
    interval_normal: np.ndarray | None = None  # (n_others, T, 2)
    interval_offset: np.ndarray | None = None  # (n_others, T, 3), s^m - r_c
    interval_gap: np.ndarray | None = None  # (n_others, T, 3)
    interval_obstacle_normal: np.ndarray | None = None  # (n_obs, T, 2)
    interval_obstacle_offset: np.ndarray | None = None  # (n_obs, T, 3), one per control point

    @classmethod
    def for_agent(cls, halfspaces: Halfspaces, agent: int) -> CorridorData:
        others = [b for b in range(halfspaces.n_agents) if b != agent]
        hs = halfspaces
        interval = {}
        if hs.inter_sample:
            interval = dict(
                interval_normal=hs.interval_normal[agent, others],
                interval_offset=hs.interval_anchor[agent, others] - hs.radius,
                interval_gap=hs.interval_gap[agent, others],
                interval_obstacle_normal=hs.interval_obstacle_normal[agent],
                interval_obstacle_offset=hs.interval_obstacle_offset[agent],
            )
        return cls(
            normal=hs.normal[agent, others],
            offset=hs.anchor[agent, others] - hs.radius,
            gap=hs.gap[agent, others],
            obstacle_normal=hs.obstacle_normal[agent],
            obstacle_offset=hs.obstacle_offset[agent],
            **interval,
        )


def least_mixing(rows: CorridorData, states: np.ndarray, dt: float, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``(n_others, T+1)``: each ``mu_ab,k`` the least value in ``[low, high]`` for which agent ``a``'s
    trajectory ``states (T+1, 4)`` satisfies the item's rows, ``max_m (n'P^m - s^m + r_c) / d^m``.

    This is the Stage-2 tie-break's own answer for the trajectory a corridor QP returns (the least
    space that attains it): the QP's ``mu`` carries only the tie-break's tiny gradient, so an
    interior-point solver leaves it wherever its tolerance stops (up to 0.2 apart between two
    formulations of the same QP, or two CPUs), while this is a function of the trajectory."""

    def need(normal, offset, gap, points):  # (n_b, K, 2), (n_b, K), (n_b, K), (K, 2)
        lhs = np.einsum("bkc,kc->bk", normal, points) - offset
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(gap > 0, lhs / np.where(gap > 0, gap, 1.0), -np.inf)

    positions = states[:, :2]
    mu = need(rows.normal, rows.offset, rows.gap, positions)
    if rows.interval_normal is not None:
        points = (positions[:-1], positions[:-1] + 0.5 * dt * states[:-1, 2:], positions[1:])
        for m, point in enumerate(points):
            interval = need(rows.interval_normal, rows.interval_offset[..., m], rows.interval_gap[..., m], point)
            mu[:, :-1] = np.maximum(mu[:, :-1], interval)
    return np.clip(mu, low, high)


class CorridorQP:
    """The corridor QP of one shape, built once; :meth:`solve` per agent and stage."""

    def __init__(self, shape: CorridorShape) -> None:
        self.shape = shape
        T, n_b, n_o = shape.horizon, shape.n_others, shape.n_obstacles
        fixed = shape.fixed_mixing
        self.layout = TrajectoryLayout(1, T, extra_per_step=0 if fixed else n_b)
        z = ca.SX.sym("z", self.layout.size)
        s_idx, u_idx = self.layout.state_index[0], self.layout.control_index[0]
        n_i = T if shape.inter_sample else 0  # intervals with inter-sample rows
        # the parameters, in the order of p; each is ordered [other b or obstacle o][step k][point m]
        self.parameters = blocks = ParameterBlocks()
        goal, Q, Qf, R = blocks.weights("")
        normal = blocks.points("normal", 2, n_b * (T + 1))
        offset = blocks.vector("offset", n_b * (T + 1))
        gap = blocks.vector("gap", n_b * (T + 1))
        obs_normal = blocks.points("obstacle_normal", 2, n_o * (T + 1))
        obs_offset = blocks.vector("obstacle_offset", n_o * (T + 1))
        tie_break = blocks.vector("tie_break", 1)
        cost_scale = blocks.vector("cost_scale", 1)
        i_normal = blocks.points("interval_normal", 2, n_b * n_i)
        i_offset = blocks.vector("interval_offset", 3 * n_b * n_i)
        i_gap = blocks.vector("interval_gap", 3 * n_b * n_i)
        i_obs_normal = blocks.points("interval_obstacle_normal", 2, n_o * n_i)
        i_obs_offset = blocks.vector("interval_obstacle_offset", 3 * n_o * n_i)
        mu_fixed = blocks.vector("mixing", n_b * (T + 1) if fixed else 0)

        def mu_of(k: int, b: int) -> ca.SX:
            """``mu_ab,k``: the parameter when fixed, else the decision variable."""
            return mu_fixed[b * (T + 1) + k] if fixed else z[int(self.layout.extra_index[k, b])]

        cost = trajectory_cost_expr(z, s_idx, u_idx, goal, Q, Qf, R)
        if n_b and not fixed:
            objective = cost_scale * cost + tie_break * ca.sum1(select(z, self.layout.extra_index))
        else:
            objective = cost_scale * cost

        g = [dynamics_rows(z, s_idx, u_idx, Dynamics(dt=shape.dt))]
        pair_rows, obstacle_rows = [], []
        for k in range(T + 1):
            p_k = select(z, s_idx[k, :2])
            for b in range(n_b):
                col = b * (T + 1) + k  # parameters are ordered [other b][step k]
                pair_rows.append(ca.dot(normal[:, col], p_k) - gap[col] * mu_of(k, b) - offset[col])
            for o in range(n_o):
                col = o * (T + 1) + k
                obstacle_rows.append(ca.dot(obs_normal[:, col], p_k) - obs_offset[col])
        for k in range(n_i):  # parameters are ordered [other b][interval k][control point m]
            points = bezier_points(z, s_idx, k, shape.dt)
            for b in range(n_b):
                col = b * T + k
                mu = mu_of(k, b)
                for m, point in enumerate(points):
                    row = ca.dot(i_normal[:, col], point) - i_gap[3 * col + m] * mu - i_offset[3 * col + m]
                    pair_rows.append(row)
            for o in range(n_o):
                col = o * T + k
                for m, point in enumerate(points):
                    obstacle_rows.append(ca.dot(i_obs_normal[:, col], point) - i_obs_offset[3 * col + m])
        g += pair_rows + obstacle_rows
        n_dyn = 4 * T
        lbg = np.concatenate([np.zeros(n_dyn), np.full(len(pair_rows), -np.inf), np.zeros(len(obstacle_rows))])
        ubg = np.concatenate([np.zeros(n_dyn), np.zeros(len(pair_rows)), np.full(len(obstacle_rows), np.inf)])
        prob = {"x": z, "p": blocks.vector_symbol, "f": objective, "g": ca.vertcat(*g)}
        self._qp = CasadiQP("corridor_qp", prob, lbg, ubg, shape.profile, shape.max_iter)

    def solve(
        self,
        stage: str,
        agent: AgentSpec,
        dynamics: Dynamics,
        weights: tuple[np.ndarray, np.ndarray, np.ndarray],
        rows: CorridorData,
        mixing_low: np.ndarray,
        mixing_high: np.ndarray,
        guess_states: np.ndarray,
        guess_controls: np.ndarray,
        tie_break: float = 0.0,
    ) -> AgentPlan:
        """Solve for one agent. ``mixing_low/high``: ``(n_others, T+1)`` bounds on ``mu_a.`` (equal,
        the fixed split, for a ``fixed_mixing`` shape)."""
        T, fixed = self.shape.horizon, self.shape.fixed_mixing
        lbz, ubz = trajectory_bounds(self.layout, [agent], dynamics)
        if fixed:
            if not np.array_equal(mixing_low, mixing_high):
                raise ValueError("a fixed-mixing corridor QP needs mixing_low == mixing_high")
            mu_guess = None
        else:
            mu_idx = self.layout.extra_index
            lbz[mu_idx] = mixing_low.T
            ubz[mu_idx] = mixing_high.T
            mu_guess = 0.5 * (mixing_low + mixing_high).T
        z0 = np.clip(self.layout.pack(guess_states[None], guess_controls[None], mu_guess), lbz, ubz)
        nominal_cost = trajectory_cost(guess_states, guess_controls, agent.goal, *weights)
        n_mu = max(mixing_low.size, 1)
        values = {
            **weight_values("", agent.goal, weights),
            "normal": rows.normal,
            "offset": rows.offset,
            "gap": rows.gap,
            "obstacle_normal": rows.obstacle_normal,
            "obstacle_offset": rows.obstacle_offset,
            "tie_break": tie_break / n_mu,
            "cost_scale": 1.0 / max(nominal_cost, 1.0),
            **self._interval_values(rows),
        }
        if fixed:
            values["mixing"] = mixing_low
        params = self.parameters.pack(values)
        z, record = self._qp.solve(stage, z0, params, lbz, ubz)
        states, controls = self.layout.split(z)
        mixing = mixing_low.copy() if fixed else self.layout.extras(z).T.reshape(self.shape.n_others, T + 1)
        cost = trajectory_cost(states[0], controls[0], agent.goal, *weights)
        return AgentPlan(states[0], controls[0], mixing, cost, record)

    def _interval_values(self, rows: CorridorData) -> dict[str, np.ndarray]:
        if not self.shape.inter_sample:
            return {}
        if rows.interval_normal is None:
            raise ValueError("this corridor QP has inter-sample rows: the halfspaces need nominal states")
        return {
            "interval_normal": rows.interval_normal,
            "interval_offset": rows.interval_offset,
            "interval_gap": rows.interval_gap,
            "interval_obstacle_normal": rows.interval_obstacle_normal,
            "interval_obstacle_offset": rows.interval_obstacle_offset,
        }
