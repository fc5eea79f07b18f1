"""The separation rows of the SCP Stage 1 as numbers, for any subset of (pair or obstacle, step).

An *item* is one pair ``i < j`` or one agent-obstacle ``(i, o)`` at one step (sampled rows,
``k = 1..T``) or on one interval (inter-sample rows, ``k = 0..T-1``). Its relative control
points are ``Q^m = P_j^m - P_i^m`` (pair) or ``Q^m = P_i^m - c_o`` (obstacle), where ``P^0 = p_k``
for sampled rows and ``P^m = (p_k, p_k + dt/2 v_k, p_{k+1})`` for inter-sample rows. With a
direction ``n`` fixed at the iterate ``z^l`` the rows

    n' Q^m(z) >= d        (d = 2r + delta for a pair, rho_o + r + delta for an obstacle)

are linear in ``z``. For sampled rows ``n = Q(z^l) / ||Q(z^l)||`` makes them the tangent halfspace
of the linearized distance (``||Q|| >= d`` linearized at ``z^l`` is exactly ``n'Q >= d``); for
inter-sample rows ``n`` is the best separating direction of ``Q(z^l)``
(:func:`planners.geometry.bezier.separating_direction`). Either way they are an inner approximation of
the separation constraint, and ``min_m n'Q^m(z^l) - d`` is the item's *margin* at ``z^l``.

A *moving obstacle* (:class:`planners.problem.MovingObstacle`) gives one item ``(i, m)`` per step
(or interval) at which it is in the airspace, with ``Q^m = P_i^m - C^m`` (its own control points,
:mod:`planners.geometry.traffic`) and the pair margin ``d = 2r + delta``: the rows are
``n'P_i^m >= d + n'C^m``, one offset per row. Its items follow the pair and obstacle items of the
same step, so a problem without moving obstacles has exactly the items it had before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from planners.geometry.bezier import separating_direction
from planners.geometry.margins import obstacle_clearances, separation_distance
from planners.geometry.traffic import moving_control_points, moving_positions
from planners.problem import Problem
from planners.solvers.layout import TrajectoryLayout

#: tiny regularization inside the distance, so a direction exists at coincident points
_DISTANCE_EPS = 1e-12


@dataclass(frozen=True)
class _Term:
    """One term ``weight * x_{agent, k + step}[component:component + 2]`` of a control point."""

    row: int  # m
    step: int
    component: int  # 0: position, 2: velocity
    weight: float


class SeparationRows:
    """Every separation item of one shape, its margins at an iterate and the rows of a subset."""

    def __init__(
        self, layout: TrajectoryLayout, n_obstacles: int, dt: float, inter_sample: bool, moving: tuple[int, ...] = ()
    ) -> None:
        """``moving``: the last present step ``S_m`` of every moving obstacle (``()``: none)."""
        n, T = layout.n_agents, layout.horizon
        self.layout, self.inter_sample = layout, inter_sample
        steps = np.arange(T) if inter_sample else np.arange(1, T + 1)
        first, second, obstacle = [], [], []
        for i in range(n):
            for j in range(i + 1, n):
                first.append(i), second.append(j), obstacle.append(-1)
            for o in range(n_obstacles):
                first.append(i), second.append(-1), obstacle.append(o)
        per_step = len(first)
        # items ordered by step (then pair/obstacle), like the variables
        self.step = np.repeat(steps, per_step)
        self.first = np.tile(np.array(first, dtype=int), len(steps))
        self.second = np.tile(np.array(second, dtype=int), len(steps))
        self.obstacle = np.tile(np.array(obstacle, dtype=int), len(steps))
        self.moving = np.full(len(self.step), -1)
        if moving:  # (i, m) at every step (interval) at which m is present, after that step's other items
            last = np.array(moving, dtype=int)
            k, i, m = (a.ravel() for a in np.meshgrid(steps, np.arange(n), np.arange(len(last)), indexing="ij"))
            keep = k < last[m] if inter_sample else k <= last[m]
            order = np.argsort(np.concatenate([self.step, k[keep]]), kind="stable")
            minus = np.full(int(keep.sum()), -1)
            self.step = np.concatenate([self.step, k[keep]])[order]
            self.first = np.concatenate([self.first, i[keep]])[order]
            self.second = np.concatenate([self.second, minus])[order]
            self.obstacle = np.concatenate([self.obstacle, minus])[order]
            self.moving = np.concatenate([self.moving, m[keep]])[order]
        self.pair = self.second >= 0
        if inter_sample:
            terms = [_Term(0, 0, 0, 1.0), _Term(1, 0, 0, 1.0), _Term(1, 0, 2, dt / 2), _Term(2, 1, 0, 1.0)]
        else:
            terms = [_Term(0, 0, 0, 1.0)]
        self.terms = terms
        self.rows_per_item = 1 + max(t.row for t in terms)

    @property
    def size(self) -> int:
        return len(self.step)

    def required(self, problem: Problem) -> np.ndarray:
        """``d`` of every item: ``2r + delta`` (pair, moving obstacle) or ``rho_o + r + delta`` (obstacle)."""
        clearances = obstacle_clearances(problem) if problem.obstacles else np.zeros(1)
        return np.where(self.pair | (self.moving >= 0), separation_distance(problem), clearances[self.obstacle])

    def _moving_points(self, problem: Problem) -> np.ndarray:
        """``(M, steps, rows_per_item, 2)``: the moving obstacles' points ``C^m`` at every step."""
        if self.inter_sample:
            return moving_control_points(problem)[0]
        return moving_positions(problem)[0][:, :, None, :]

    def relative(self, problem: Problem, z: np.ndarray) -> np.ndarray:
        """``(items, rows_per_item, 2)``: the relative control points ``Q^m`` of every item at ``z``."""
        states, _ = self.layout.split(z)
        dt = problem.dynamics.dt
        if self.inter_sample:
            p, v = states[..., :2], states[..., 2:]
            points = np.stack([p[:, :-1], p[:, :-1] + 0.5 * dt * v[:, :-1], p[:, 1:]], axis=2)  # (N, T, 3, 2)
        else:
            points = states[:, :, None, :2]  # (N, T+1, 1, 2)
        pair, obs, moving = self.pair, self.obstacle >= 0, self.moving >= 0
        relative = np.empty((self.size, self.rows_per_item, 2))
        relative[pair] = points[self.second[pair], self.step[pair]] - points[self.first[pair], self.step[pair]]
        if moving.any():
            fixed = self._moving_points(problem)[self.moving[moving], self.step[moving]]
            relative[moving] = points[self.first[moving], self.step[moving]] - fixed
        if obs.any():
            centers = np.array([o.center for o in problem.obstacles])
            relative[obs] = points[self.first[obs], self.step[obs]] - centers[self.obstacle[obs]][:, None, :]
        return relative

    def directions(self, relative: np.ndarray) -> np.ndarray:
        """``(items, 2)``: ``n`` of every item (unit normal of the tangent, or best separating direction)."""
        if self.inter_sample:
            return separating_direction(relative)
        q = relative[:, 0]
        return q / np.sqrt(np.sum(q * q, axis=1, keepdims=True) + _DISTANCE_EPS)

    @staticmethod
    def margins(relative: np.ndarray, directions: np.ndarray, required: np.ndarray) -> np.ndarray:
        """``min_m n'Q^m - d`` of every item: negative where its rows are violated."""
        return np.min(np.einsum("imc,ic->im", relative, directions), axis=1) - required

    def rows(
        self, problem: Problem, items: np.ndarray, directions: np.ndarray, required: np.ndarray
    ) -> tuple[sp.csc_matrix, np.ndarray]:
        """``(G, lower)`` with ``G z >= lower`` the rows ``n'Q^m(z) >= d`` of ``items`` (indices),
        ``rows_per_item`` consecutive rows per item; explicit zeros are kept, so the pattern
        depends on ``items`` only."""
        s_idx = self.layout.state_index
        n = directions[items]  # (S, 2)
        k, i, j, pair = self.step[items], self.first[items], self.second[items], self.pair[items]
        rows, cols, vals = [], [], []
        base = np.arange(len(items)) * self.rows_per_item
        signed = [(np.where(pair, j, i), np.ones(len(items)), np.ones(len(items), dtype=bool)), (i, -1.0, pair)]
        for term in self.terms:
            for agent, sign, mask in signed:
                sign = np.broadcast_to(sign, mask.shape)[mask]
                for axis in (0, 1):
                    rows.append(base[mask] + term.row)
                    cols.append(s_idx[agent[mask], k[mask] + term.step, term.component + axis])
                    vals.append(sign * term.weight * n[mask, axis])
        shape = (len(items) * self.rows_per_item, self.layout.size)
        G = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape)
        offset = required[items].copy()
        obstacle = self.obstacle[items]
        if problem.obstacles:  # n'(P_i - c) >= d  <=>  n'P_i >= d + n'c
            centers = np.array([o.center for o in problem.obstacles])
            obs = obstacle >= 0
            offset[obs] += np.sum(n[obs] * centers[obstacle[obs]], axis=1)
        lower = np.repeat(offset, self.rows_per_item)
        moving = self.moving[items] >= 0
        if moving.any():  # n'(P_i^m - C^m) >= d  <=>  n'P_i^m >= d + n'C^m, one offset per row
            fixed = self._moving_points(problem)[self.moving[items][moving], k[moving]]  # (S_m, rows, 2)
            shift = np.zeros((len(items), self.rows_per_item))
            shift[moving] = np.einsum("imc,ic->im", fixed, n[moving])
            lower = lower + shift.ravel()
        return G, lower
