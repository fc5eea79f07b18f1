"""P5's joint corridor QP with screened rows: the same QP as :mod:`planners.corridors.joint_qp`,
carrying only the items near the start, with check-and-add until every row holds.

An *item* is one pair ``(i, j)`` and step ``k`` with its rows (both agents' sample rows of step ``k``
and their inter-sample rows of interval ``k``, all of which share ``mu_ij,k``), or one agent, obstacle
and step with its rows. The QP is solved over the items whose least slack at the start (the nominal
trajectories, ``mu`` at ``mu_0``) is at most ``screen_margin`` (m); every row left out is then
evaluated at the solution and the items with a row violated by more than ``add_tol`` (m) are added
and the QP solved again.

Why the answer is the joint QP's: ``mu_ij,k`` appears only in its own item's rows and in its own
tie-break term ``w (mu_ij,k - 1/2)^2``, whose least value over the bounds is at
``mu_0 = clip(1/2, mu_lo, mu_hi)``. Leaving an item out (its rows dropped, its ``mu`` at ``mu_0``) is
therefore a relaxation of the joint QP with the same objective, and a solution of the relaxation
that satisfies every row left out is feasible for the joint QP: it is the joint QP's solution (the
QP is strictly convex in the trajectories and in ``mu``).

The matrices are numeric (:mod:`planners.solvers.matrices`), solved by PIQP's own API
(:mod:`planners.solvers.piqp_sparse`) with the settings of the QP profile; the IPOPT profile of the
retry chain stays with the symbolic QP (every row), the reference.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import scipy.sparse as sp

from planners.corridors.joint_qp import JointShape, JointSolution, cost_scale
from planners.corridors.screening import (
    check_and_add,
    mixing_columns,
    row_bounds,
    screened_items,
    screened_profile,
)
from planners.geometry.halfspaces import Halfspaces
from planners.problem import Dynamics, Problem
from planners.results import TrajectorySet
from planners.solvers.bounds import trajectory_bounds
from planners.solvers.layout import TrajectoryLayout
from planners.solvers.matrices import cost_matrices, dynamics_matrix
from planners.solvers.piqp_sparse import PiqpQP


@dataclass(frozen=True)
class ScreenedJointShape:
    """A :class:`JointShape` (its profile a PIQP one) solved with screened rows: the items with least
    slack at most ``screen_margin`` (m) at the start in the QP."""

    joint: JointShape
    screen_margin: float


@dataclass(frozen=True, eq=False)
class _JointRows:
    """Every row of one joint shape, built once, as index arrays into the halfspace library.

    Row ``r`` reads its normal, offset and gap from the library's arrays of its block (``block[r]``:
    0 the pair sample rows, 1 the pair inter-sample rows, 2 the obstacle sample rows, 3 the obstacle
    inter-sample rows), at the pair ``(first, second)`` or (agent ``first``, obstacle ``second``), step or interval
    ``step`` and control point ``point``; ``upper`` marks ``n'P - g mu <= s - r_c`` (the first agent's
    side), the others are ``>=`` rows; ``item`` is its item and ``mixing`` the index of its ``mu`` in
    ``(pair, step)`` order (-1: an obstacle row). ``G`` holds the pattern (``P^0 = p_k``,
    ``P^1 = p_k + dt/2 v_k``, ``P^2 = p_{k+1}``) with, per stored entry, its row, the axis of the
    normal it takes and its factor (1, or dt/2 on a velocity)."""

    block: np.ndarray
    first: np.ndarray
    second: np.ndarray
    step: np.ndarray
    point: np.ndarray
    upper: np.ndarray
    item: np.ndarray
    mixing: np.ndarray
    G: sp.csr_matrix
    entry_row: np.ndarray
    entry_axis: np.ndarray
    entry_factor: np.ndarray

    @classmethod
    def build(cls, shape: JointShape, layout: TrajectoryLayout) -> _JointRows:
        n, T, n_o, dt = shape.n_agents, shape.horizon, shape.n_obstacles, shape.dt
        pairs = np.array(list(combinations(range(n), 2)), dtype=int).reshape(-1, 2)
        n_p, s_idx = len(pairs), layout.state_index
        none = np.zeros(0, dtype=int)  # each list starts empty-but-typed: a shape may have no rows at all
        fields: dict[str, list[np.ndarray]] = {f: [none] for f in ("block", "first", "second", "step", "point")}
        side = [none]  # the agent whose position each row reads
        entries = [(none, none, 0, 1.0)]  # (row, column, axis, factor)
        # (block, steps, control point m, with velocity?, position step offset)
        sets = [(0, np.arange(T + 1), 0, False, 0)]
        if shape.inter_sample:
            sets += [(1, np.arange(T), 0, False, 0), (1, np.arange(T), 1, True, 0), (1, np.arange(T), 2, False, 1)]
        row = 0
        for block, steps, m, with_velocity, shift in sets:
            K = len(steps)
            groups = []
            if n_p:  # both agents of each pair: (pair, side, step)
                p, s, k = np.meshgrid(np.arange(n_p), np.arange(2), np.arange(K), indexing="ij")
                groups.append((block, pairs[p, 0], pairs[p, 1], pairs[p, s], k))
            if n_o:  # each agent and obstacle: (agent, obstacle, step)
                a, o, k = np.meshgrid(np.arange(n), np.arange(n_o), np.arange(K), indexing="ij")
                groups.append((block + 2, a, o, a, k))
            for b, first, second, agent, k in groups:
                count = k.size
                rows = row + np.arange(count)
                values = (np.full(count, b), first, second, steps[k], np.full(count, m))
                for name, value in zip(fields, values, strict=True):
                    fields[name].append(np.ravel(value))
                side.append(np.ravel(agent))
                position = steps[np.ravel(k)] + shift
                for axis in range(2):
                    entries.append((rows, s_idx[np.ravel(agent), position, axis], axis, 1.0))
                    if with_velocity:
                        entries.append((rows, s_idx[np.ravel(agent), position, 2 + axis], axis, 0.5 * dt))
                row += count
        block, first, second, step, point = (np.concatenate(fields[f]).astype(int) for f in fields)
        is_pair = block < 2
        # the pair index of (first, second), and each row's item
        pair_index = np.full((n, n), -1)
        pair_index[pairs[:, 0], pairs[:, 1]] = np.arange(n_p)
        pair_of = np.where(is_pair, pair_index[first, np.where(is_pair, second, 0)], -1)
        mixing = np.where(is_pair, pair_of * (T + 1) + step, -1)
        obstacle_item = n_p * (T + 1) + (first * n_o + second) * (T + 1) + step
        item = np.where(is_pair, mixing, obstacle_item)
        upper = is_pair & (np.concatenate(side) == first)
        r = np.concatenate([e[0] for e in entries])
        c = np.concatenate([e[1] for e in entries])
        axis = np.concatenate([np.full(e[0].size, e[2]) for e in entries])
        factor = np.concatenate([np.full(e[0].size, e[3]) for e in entries])
        G = sp.csr_matrix((np.arange(len(r), dtype=float), (r, c)), shape=(row, layout.size))
        order = G.data.astype(int)
        return cls(block, first, second, step, point, upper, item, mixing, G, r[order], axis[order], factor[order])

    @property
    def n_items(self) -> int:
        return int(self.item.max()) + 1 if self.item.size else 0

    def values(self, hs: Halfspaces) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
        """``(G, h, gap)`` of ``hs``: row ``r`` is ``G_r z - gap_r mu <= h_r`` (upper) or ``>= h_r``."""
        normal = np.zeros((len(self.block), 2))
        h, gap = np.zeros(len(self.block)), np.zeros(len(self.block))
        f, s, k, m = self.first, self.second, self.step, self.point
        for b in range(4):
            at = np.flatnonzero(self.block == b)
            if not at.size:
                continue
            fi, si, ki, mi = f[at], s[at], k[at], m[at]
            if b == 0:
                normal[at], h[at], gap[at] = hs.normal[fi, si, ki], hs.anchor[fi, si, ki], hs.gap[fi, si, ki]
            elif b == 1:
                normal[at] = hs.interval_normal[fi, si, ki]
                h[at], gap[at] = hs.interval_anchor[fi, si, ki, mi], hs.interval_gap[fi, si, ki, mi]
            elif b == 2:
                normal[at], h[at] = hs.obstacle_normal[fi, si, ki], hs.obstacle_offset[fi, si, ki]
            else:
                normal[at], h[at] = hs.interval_obstacle_normal[fi, si, ki], hs.interval_obstacle_offset[fi, si, ki, mi]
        pair = self.block < 2
        h[pair] += np.where(self.upper[pair], -hs.radius, hs.radius)  # s - r_c (upper) or s + r_c
        G = self.G.copy()
        G.data = normal[self.entry_row, self.entry_axis] * self.entry_factor
        return G, h, gap


class ScreenedJointQP:
    """P5's joint QP of one shape with screened rows; :meth:`solve` as :meth:`JointCorridorQP.solve`."""

    def __init__(self, shape: ScreenedJointShape) -> None:
        joint = shape.joint
        profile = screened_profile(joint.profile, shape.screen_margin, "joint")
        self.shape = shape
        self.pairs = list(combinations(range(joint.n_agents), 2))
        # the agents i < j of each pair, as index arrays
        self._first, self._second = (np.array([p[s] for p in self.pairs], dtype=int) for s in (0, 1))
        self.layout = TrajectoryLayout(joint.n_agents, joint.horizon)
        self._rows = _JointRows.build(joint, self.layout)
        self._D = dynamics_matrix(self.layout, Dynamics(dt=joint.dt))
        self._qp = PiqpQP(profile.piqp_settings(joint.max_iter))
        self.rounds = 0  # check-and-add rounds over the life of this solver (profiling)

    def solve(
        self,
        problem: Problem,
        weights: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
        halfspaces: Halfspaces,
        nominal: TrajectorySet,
        bounded: bool,
        tie_break: float,
    ) -> JointSolution:
        """The joint QP (the arguments of :meth:`planners.corridors.joint_qp.JointCorridorQP.solve`)."""
        started = time.perf_counter()
        joint, layout, rows = self.shape.joint, self.layout, self._rows
        if joint.inter_sample and not halfspaces.inter_sample:
            raise ValueError("this joint QP has inter-sample rows: the halfspaces need nominal states")
        T, n_p = joint.horizon, len(self.pairs)
        lbz, ubz = trajectory_bounds(layout, problem.agents, problem.dynamics)
        P, q = cost_matrices(layout, problem.agents, weights, cost_scale(problem, weights, nominal))
        low, high = halfspaces.mixing_bounds(bounded)
        first, second = self._first, self._second
        # per mu (pair, step): its bounds and mu_0, the least of its tie-break term over them
        mu_low = low[first, second].reshape(-1) if n_p else np.zeros(0)
        mu_high = high[first, second].reshape(-1) if n_p else np.zeros(0)
        mu_0 = np.clip(0.5, mu_low, mu_high)
        weight = tie_break / max(n_p * (T + 1), 1)  # w of w (mu - 1/2)^2
        G, h, gap = rows.values(halfspaces)
        sign = np.where(rows.upper, 1.0, -1.0)
        mu_at_rest = np.append(mu_0, 0.0)[rows.mixing]  # mu_0 on pair rows, 0 on obstacle rows

        def slack(z: np.ndarray) -> np.ndarray:  # >= 0 where a row holds with mu at mu_0
            return sign * (h + gap * mu_at_rest - G @ z)

        z_start = np.clip(layout.pack(nominal.states, nominal.controls), lbz, ubz)
        active = screened_items(rows.item, slack(z_start), rows.n_items, self.shape.screen_margin)
        self._qp.reset()  # a solve never depends on the solves before it
        end = check_and_add(
            lambda active: self._solve_active(G, h, gap, active, P, q, lbz, ubz, mu_low, mu_high, mu_0, weight),
            slack,
            rows.item,
            active,
        )
        self.rounds += end.solves
        states, controls = layout.split(end.z)
        mixing = np.zeros((joint.n_agents, joint.n_agents, T + 1))
        if n_p:
            mu = end.extra.reshape(n_p, T + 1)
            mixing[first, second] = mu
            mixing[second, first] = 1.0 - mu
        record = end.record("joint", time.perf_counter() - started)
        return JointSolution(TrajectorySet(states, controls), mixing, record)

    def _solve_active(self, G, h, gap, active, P, q, lbz, ubz, mu_low, mu_high, mu_0, weight):
        """The QP over the rows of the ``active`` items and their ``mu`` (the others at ``mu_0``)."""
        rows, nz = self._rows, self.layout.size
        selected = np.flatnonzero(active[rows.item])
        G, h, gap, upper = G[selected], h[selected], gap[selected], rows.upper[selected]
        G, mu_items = mixing_columns(G, gap, rows.mixing[selected])
        m = len(mu_items)
        P = sp.block_diag([P, sp.diags(np.full(m, 2.0 * weight))], format="csc")
        q = np.concatenate([q, np.full(m, -weight)])  # w (mu - 1/2)^2 = 1/2 (2w) mu^2 - w mu + w/4
        D = sp.hstack([self._D, sp.csc_matrix((self._D.shape[0], m))], format="csc")
        h_l, h_u = row_bounds(h, upper)
        x_l = np.concatenate([lbz, mu_low[mu_items]])
        x_u = np.concatenate([ubz, mu_high[mu_items]])
        solution = self._qp.solve(P, q, D, np.zeros(D.shape[0]), G, h_l, h_u, x_l, x_u)
        mu = mu_0.copy()
        mu[mu_items] = solution.x[nz:]
        return solution.x[:nz], mu, solution
