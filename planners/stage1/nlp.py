"""Stage 1: the central trajectory NLP over all agents (CasADi + IPOPT).

    min  sum_i J_i(X_i, U_i; theta~_i)
    s.t. x_{i,k+1} = A x_{i,k} + B u_{i,k}, bounds, x_{i,0} = x0_i, x_{i,k>=L_i} = goal_i
         ||p_{i,k} - p_{j,k}||^2 >= (2r + delta)^2          (pairs i < j, k = 1..T)
         ||p_{i,k} - c_o||^2     >= (rho_o + r + delta)^2   (obstacles o, k = 1..T)

With ``inter_sample=True`` (``MechanismOptions.inter_sample_safety``) the sampled separation
rows are replaced by rows that hold over continuous time. On interval ``k`` the position is the
quadratic Bezier curve with control points ``P0 = p_k, P1 = p_k + dt/2 v_k, P2 = p_{k+1}``; for
the relative curve ``Q^m = P_j^m - P_i^m`` of a pair and its midpoint ``w = (Q0 + 2 Q1 + Q2)/4``:

         Q^m' w >= (2r + delta) ||w||      m = 0, 1, 2, every interval k = 0..T-1

so the whole relative curve lies in the halfspace ``{q : n'q >= 2r + delta}``, ``n = w/||w||``
(a Bezier curve stays in the convex hull of its control points), hence ``||q(t)|| >= 2r + delta``
for every ``t``. Obstacles likewise with ``R^m = P_i^m - c_o`` and ``rho_o + r + delta``. These are
also the nominal margins the inter-sample corridor rows (:mod:`planners.geometry.halfspaces`) need to
contain the nominal trajectory for every bounded split.

**Moving obstacles** (:class:`planners.problem.MovingObstacle`) are kept ``2r + delta`` away like
another agent while they are in the airspace: ``||p_i,k - c_m,k||^2 >= (2r + delta)^2`` at their
steps, or the halfspace rows above with ``Q^j = P_i^j - C^j`` (their control points) on their
intervals; their points are a parameter block, their presence (``CentralShape.moving``) is shape.

The solver is built once per shape ``(N, T, n_obstacles, dt, ...)`` and reused: weights, goals
and obstacle data are parameters; starts, landing and limits are variable bounds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planners.cost import trajectory_cost
from planners.geometry.margins import obstacle_clearances, separation_distance
from planners.geometry.traffic import moving_control_points, moving_positions
from planners.problem import Dynamics, Problem
from planners.results import SolveRecord, Stage1Result, TrajectorySet
from planners.solvers.bounds import trajectory_bounds
from planners.solvers.layout import TrajectoryLayout
from planners.solvers.parameters import ParameterBlocks, weight_values
from planners.solvers.settings import IPOPT_ACCEPTED, IPOPT_NLP_OPTIONS, NLP_MAX_ITER
from planners.solvers.symbolic import bezier_points, dynamics_rows, select, trajectory_cost_expr


@dataclass(frozen=True)
class CentralShape:
    """What a built Stage-1 solver depends on (the solver cache's key)."""

    n_agents: int
    horizon: int
    n_obstacles: int
    dt: float
    inter_sample: bool = False
    max_iter: int = NLP_MAX_ITER
    moving: tuple[int, ...] = ()  # the last present step S_m of every moving obstacle


#: keeps the norm in the inter-sample rows differentiable at zero (the rows keep it >= 2r)
_NORM_EPS = 1e-12


def _halfspace_rows(points: list[ca.SX], distance) -> list[ca.SX]:
    """``Q^m' w - distance ||w|| >= 0`` for the control points ``Q^m`` of one relative curve."""
    mid = (points[0] + 2 * points[1] + points[2]) / 4
    norm = ca.sqrt(ca.sumsqr(mid) + _NORM_EPS)
    return [ca.dot(q, mid) - distance * norm for q in points]


def _moving_values(problem: Problem, inter_sample: bool) -> np.ndarray:
    """The moving obstacles' points in the order of the block ``moving_points``: per moving obstacle,
    its centre at steps ``1..S_m``, or its three control points on intervals ``0..S_m-1``."""
    if not problem.moving_obstacles:
        return np.zeros((0, 2))
    if inter_sample:
        points, present = moving_control_points(problem)
        return np.concatenate([points[m, present[m]].reshape(-1, 2) for m in range(len(points))])
    centres, present = moving_positions(problem)
    present[:, 0] = False  # the start is a bound, as for the pairs
    return np.concatenate([centres[m, present[m]] for m in range(len(centres))])


def central_values(problem: Problem, weights, cost_scale: float, inter_sample: bool = False) -> dict[str, object]:
    """The values of the NLP's parameter blocks for ``problem`` with reported ``weights``."""
    values: dict[str, object] = {}
    for i, agent in enumerate(problem.agents):
        values.update(weight_values(f"a{i}_", agent.goal, weights[i]))
    values["obstacle_centers"] = np.array([o.center for o in problem.obstacles]).reshape(-1, 2)
    values["obstacle_clearances"] = obstacle_clearances(problem)
    values["pair_distance"] = separation_distance(problem)
    values["moving_points"] = _moving_values(problem, inter_sample)
    values["cost_scale"] = cost_scale
    return values


def total_cost(problem: Problem, weights, trajectories: TrajectorySet) -> float:
    """``sum_i J_i(X_i, U_i; weights_i)``."""
    return float(
        sum(
            trajectory_cost(trajectories.states[i], trajectories.controls[i], a.goal, *weights[i])
            for i, a in enumerate(problem.agents)
        )
    )


def central_start(layout: TrajectoryLayout, problem: Problem, weights, guess: TrajectorySet):
    """``(lbz, ubz, z0, cost_scale)``: the bounds, the guess clipped into them, and the cost scale
    ``1 / J(guess)`` (the cost of order one at the start)."""
    lbz, ubz = trajectory_bounds(layout, problem.agents, problem.dynamics)
    z0 = np.clip(layout.pack(guess.states, guess.controls), lbz, ubz)
    return lbz, ubz, z0, 1.0 / max(total_cost(problem, weights, guess), 1.0)


class CentralNLP:
    """The Stage-1 NLP for one shape, built once; call :meth:`solve` per problem."""

    def __init__(self, shape: CentralShape, ipopt_options: dict | None = None) -> None:
        self.shape = shape
        n, T = shape.n_agents, shape.horizon
        self.layout = TrajectoryLayout(n, T)
        z = ca.SX.sym("z", self.layout.size)
        s_idx, u_idx = self.layout.state_index, self.layout.control_index
        # the parameters (values: central_values): goals and weights, obstacles, distances, cost scale
        self.parameters = blocks = ParameterBlocks()
        cost = 0
        for i in range(n):
            goal, Q, Qf, R = blocks.weights(f"a{i}_")
            cost += trajectory_cost_expr(z, s_idx[i], u_idx[i], goal, Q, Qf, R)
        centers = blocks.points("obstacle_centers", 2, shape.n_obstacles)
        clearances = blocks.vector("obstacle_clearances", shape.n_obstacles)
        pair_distance = blocks.vector("pair_distance", 1)
        cost_scale = blocks.vector("cost_scale", 1)
        last = shape.moving
        count = sum(3 * S for S in last) if shape.inter_sample else sum(last)
        moving_points = blocks.points("moving_points", 2, count)
        column = np.cumsum([0, *(3 * S if shape.inter_sample else S for S in last)])  # each one's first point
        dyn = Dynamics(dt=shape.dt)

        g, lbg = [], []
        for i in range(n):
            rows = dynamics_rows(z, s_idx[i], u_idx[i], dyn)
            g.append(rows)
            lbg.append(np.zeros(rows.shape[0]))
        if shape.inter_sample:
            for k in range(T):
                points = [bezier_points(z, s_idx[i], k, shape.dt) for i in range(n)]
                for i in range(n):
                    for j in range(i + 1, n):
                        relative = [pj - pi for pi, pj in zip(points[i], points[j], strict=True)]
                        g.extend(_halfspace_rows(relative, pair_distance))
                        lbg.append(np.zeros(3))
                    for o in range(shape.n_obstacles):
                        relative = [p - centers[:, o] for p in points[i]]
                        g.extend(_halfspace_rows(relative, clearances[o]))
                        lbg.append(np.zeros(3))
                    for m in (m for m, S in enumerate(last) if k < S):
                        fixed = [moving_points[:, column[m] + 3 * k + j] for j in range(3)]
                        g.extend(_halfspace_rows([p - c for p, c in zip(points[i], fixed, strict=True)], pair_distance))
                        lbg.append(np.zeros(3))
        else:
            for k in range(1, T + 1):
                p = [select(z, s_idx[i, k, :2]) for i in range(n)]
                for i in range(n):
                    for j in range(i + 1, n):
                        g.append(ca.sumsqr(p[i] - p[j]) - pair_distance**2)
                        lbg.append([0.0])
                    for o in range(shape.n_obstacles):
                        g.append(ca.sumsqr(p[i] - centers[:, o]) - clearances[o] ** 2)
                        lbg.append([0.0])
                    for m in (m for m, S in enumerate(last) if k <= S):
                        g.append(ca.sumsqr(p[i] - moving_points[:, column[m] + k - 1]) - pair_distance**2)
                        lbg.append([0.0])
        g = ca.vertcat(*g)
        self._lbg = np.concatenate([np.asarray(v, dtype=float) for v in lbg])
        n_dyn = n * T * 4
        self._ubg = np.concatenate([np.zeros(n_dyn), np.full(g.shape[0] - n_dyn, np.inf)])
        options = dict(IPOPT_NLP_OPTIONS)
        options["ipopt.max_iter"] = shape.max_iter
        options.update(ipopt_options or {})
        self._solver = ca.nlpsol(
            "central_nlp", "ipopt", {"x": z, "p": blocks.vector_symbol, "f": cost_scale * cost, "g": g}, options
        )

    def solve(
        self,
        problem: Problem,
        weights: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        guess: TrajectorySet,
    ) -> Stage1Result:
        """Solve for ``problem`` with reported ``weights[i] = (Q~, Qf~, R~)`` from ``guess``."""
        lbz, ubz, z0, cost_scale = central_start(self.layout, problem, weights, guess)
        params = self.parameters.pack(central_values(problem, weights, cost_scale, self.shape.inter_sample))
        started = time.perf_counter()
        sol = self._solver(x0=z0, p=params, lbx=lbz, ubx=ubz, lbg=self._lbg, ubg=self._ubg)
        seconds = time.perf_counter() - started
        stats = self._solver.stats()
        status = str(stats.get("return_status", "unknown"))
        z = np.asarray(sol["x"]).ravel()
        states, controls = self.layout.split(z)
        objective = total_cost(problem, weights, TrajectorySet(states, controls))
        success = status in IPOPT_ACCEPTED and bool(np.all(np.isfinite(z)))
        record = SolveRecord("stage1", success, status, int(stats.get("iter_count", -1)), seconds)
        return Stage1Result(TrajectorySet(states, controls), float(objective), record)
