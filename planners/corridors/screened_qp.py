"""The agent-level corridor QP with screened rows: the same QP as :mod:`planners.corridors.corridor_qp`,
carrying only the rows near the start, with check-and-add until every row holds.

Agent ``a``'s corridor QP has a row for every other agent ``b`` and step ``k`` (and, with the
inter-sample rows, three per interval), but in a queue only the neighbours come close: at ``N = 20``
each QP carries ~17,000 pair rows of which a few hundred can bind. An *item* is one (other agent or
obstacle, step) with its rows (the sample row of step ``k`` and the inter-sample rows of interval
``k``, which share ``mu_ab,k``). The QP is solved over the items whose least slack at the guess is at
most ``screen_margin`` (m), with ``mu`` fixed at ``mu_lo`` for the rest; then every row left out is
evaluated at the solution and the items with a row violated by more than ``add_tol`` (m) are added
and the QP solved again.

Why the answer is the full QP's: with ``mu`` a variable the objective's tie-break
``w sum mu`` (``w > 0``) pushes each ``mu_ab,k`` to the least value its rows allow, which is ``mu_lo``
for an item whose rows hold there. So the accepted solution, with ``mu_lo`` for the items left out,
satisfies every row of the full QP and is optimal for a relaxation of it: it is the full QP's
solution (the QP is strictly convex in the trajectory). With ``mu`` fixed (the final re-solve and
the execution) the rows left out are simply checked.

The matrices are numeric (the cost and dynamics of :mod:`planners.solvers.matrices`), solved by
PIQP's own API (:mod:`planners.solvers.piqp_sparse`) with the PIQP settings of the QP profile; the
IPOPT profile of a retry chain stays with the symbolic QP (all rows), the reference.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from planners.corridors.corridor_qp import CorridorData, CorridorShape
from planners.corridors.screening import (
    check_and_add,
    mixing_columns,
    row_bounds,
    screened_items,
    screened_profile,
)
from planners.cost import trajectory_cost
from planners.problem import AgentSpec, Dynamics
from planners.results import AgentPlan
from planners.solvers.bounds import trajectory_bounds
from planners.solvers.layout import TrajectoryLayout
from planners.solvers.matrices import cost_matrices, dynamics_matrix
from planners.solvers.piqp_sparse import PiqpQP


@dataclass(frozen=True)
class ScreenedShape:
    """A :class:`CorridorShape` (its profile a PIQP one) solved with screened rows: the items with
    least slack at most ``screen_margin`` (m) at the guess start in the QP."""

    corridor: CorridorShape
    screen_margin: float


@dataclass(frozen=True, eq=False)
class _RowPattern:
    """The rows of one shape, built once: pair rows ``n'P^m - gap mu <= s`` (``upper``) and obstacle rows
    ``n'P^m >= o``, ordered by :attr:`CorridorData` block (sample rows, then per control point ``m`` the
    inter-sample ones). For each row its ``item`` ((other agent or obstacle, step): pair items first)
    and the index of its ``mu`` in ``(n_others, T+1)`` order (-1: an obstacle row); ``G``'s pattern
    (``P^0 = p_k``, ``P^1 = p_k + dt/2 v_k``, ``P^2 = p_{k+1}``) with, per stored entry, the row and axis
    of the normal it takes and its factor (1, or dt/2 on a velocity)."""

    item: np.ndarray
    mixing: np.ndarray
    upper: np.ndarray
    G: sp.csr_matrix
    entry_row: np.ndarray
    entry_axis: np.ndarray
    entry_factor: np.ndarray

    @classmethod
    def build(cls, shape: CorridorShape, layout: TrajectoryLayout) -> _RowPattern:
        T, dt, n_b, n_o = shape.horizon, shape.dt, shape.n_others, shape.n_obstacles
        s_idx = layout.state_index[0]
        pair_item = np.arange(n_b * (T + 1)).reshape(n_b, T + 1)
        obstacle_item = n_b * (T + 1) + np.arange(n_o * (T + 1)).reshape(n_o, T + 1)
        steps = np.arange(T + 1)
        # (position step, with velocity?) of each control point, for the sample rows and per m
        points = [(steps, False)]
        if shape.inter_sample:
            k = np.arange(T)
            points += [(k, False), (k, True), (k + 1, False)]
        item, mixing, upper, entries = [], [], [], []  # entries: (row, column, axis, factor)
        row = 0
        for step, with_velocity in points:
            K = len(step)
            for items, is_pair in ((pair_item[:, :K], True), (obstacle_item[:, :K], False)):
                n = items.shape[0]
                rows = row + np.arange(n * K).reshape(n, K)
                item.append(items.ravel())
                mixing.append(items.ravel() if is_pair else np.full(n * K, -1))
                upper.append(np.full(n * K, is_pair))
                for axis in range(2):
                    columns = np.broadcast_to(s_idx[step, axis], (n, K))
                    entries.append((rows, columns, axis, 1.0))
                    if with_velocity:
                        columns = np.broadcast_to(s_idx[step, 2 + axis], (n, K))
                        entries.append((rows, columns, axis, 0.5 * dt))
                row += n * K
        r = np.concatenate([e[0].ravel() for e in entries]).astype(int)
        c = np.concatenate([e[1].ravel() for e in entries]).astype(int)
        axis = np.concatenate([np.full(e[0].size, e[2]) for e in entries])
        factor = np.concatenate([np.full(e[0].size, e[3]) for e in entries])
        # the CSR matrix of the pattern, and which COO entry each stored value is (no duplicates)
        G = sp.csr_matrix((np.arange(len(r), dtype=float), (r, c)), shape=(row, layout.size))
        order = G.data.astype(int)
        return cls(
            np.concatenate(item), np.concatenate(mixing), np.concatenate(upper).astype(bool), G,
            r[order], axis[order], factor[order],
        )  # fmt: skip

    def values(self, rows: CorridorData, inter_sample: bool) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
        """``(G, h, gap)`` of ``rows`` in this pattern's order (``gap`` 0 on the obstacle rows)."""
        normal, offset, gap = [rows.normal], [rows.offset], [rows.gap]
        obstacle_gap = np.zeros_like(rows.obstacle_offset)
        normal.append(rows.obstacle_normal)
        offset.append(rows.obstacle_offset)
        gap.append(obstacle_gap)
        if inter_sample:
            if rows.interval_normal is None:
                raise ValueError("this corridor QP has inter-sample rows: the halfspaces need nominal states")
            for m in range(3):
                normal += [rows.interval_normal, rows.interval_obstacle_normal]
                offset += [rows.interval_offset[..., m], rows.interval_obstacle_offset[..., m]]
                gap += [rows.interval_gap[..., m], np.zeros_like(rows.interval_obstacle_offset[..., m])]
        normals = np.concatenate([n.reshape(-1, 2) for n in normal])
        G = self.G.copy()
        G.data = normals[self.entry_row, self.entry_axis] * self.entry_factor
        return G, np.concatenate([o.ravel() for o in offset]), np.concatenate([g.ravel() for g in gap])


def _at(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``values[index]``, 0 where ``index`` is -1 (an obstacle row has no ``mu``)."""
    return np.append(values, 0.0)[index]


class ScreenedCorridorQP:
    """The corridor QP of one shape with screened rows; :meth:`solve` as :meth:`CorridorQP.solve`."""

    def __init__(self, shape: ScreenedShape) -> None:
        corridor = shape.corridor
        profile = screened_profile(corridor.profile, shape.screen_margin, "corridor")
        self.shape = shape
        self.layout = TrajectoryLayout(1, corridor.horizon)
        self._pattern = _RowPattern.build(corridor, self.layout)
        self._D = dynamics_matrix(self.layout, Dynamics(dt=corridor.dt))
        self._qp = PiqpQP(profile.piqp_settings(corridor.max_iter))
        self.rounds = 0  # check-and-add rounds over the life of this solver (profiling)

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
        """Solve for one agent (the arguments of :meth:`planners.corridors.corridor_qp.CorridorQP.solve`)."""
        started = time.perf_counter()
        corridor, layout = self.shape.corridor, self.layout
        T, fixed = corridor.horizon, corridor.fixed_mixing
        if fixed and not np.array_equal(mixing_low, mixing_high):
            raise ValueError("a fixed-mixing corridor QP needs mixing_low == mixing_high")
        lbz, ubz = trajectory_bounds(layout, [agent], dynamics)
        nominal_cost = trajectory_cost(guess_states, guess_controls, agent.goal, *weights)
        P, q = cost_matrices(layout, [agent], [weights], 1.0 / max(nominal_cost, 1.0))
        pattern = self._pattern
        G, h, gap = pattern.values(rows, corridor.inter_sample)
        low = np.ravel(mixing_low)
        # each row's slack at mu = mu_lo (variable mu) or the fixed mu (then moved into h), >= 0 where it holds
        mu_term = gap * _at(low, pattern.mixing)
        if fixed:
            h, mu_term = h + mu_term, np.zeros_like(h)
        sign = np.where(pattern.upper, 1.0, -1.0)

        def slack(z: np.ndarray) -> np.ndarray:
            return sign * (h + mu_term - G @ z)

        z_guess = np.clip(layout.pack(guess_states[None], guess_controls[None]), lbz, ubz)
        n_items = (corridor.n_others + corridor.n_obstacles) * (T + 1)
        active = screened_items(pattern.item, slack(z_guess), n_items, self.shape.screen_margin)
        n_mu = max(low.size, 1)
        self._qp.reset()  # a solve never depends on the solves before it
        end = check_and_add(
            lambda active: self._solve_active(
                G, h, gap, active, P, q, lbz, ubz, mixing_low, mixing_high, tie_break / n_mu
            ),
            slack,
            pattern.item,
            active,
        )
        self.rounds += end.solves
        states, controls = layout.split(end.z)
        mixing = mixing_low.copy() if fixed else end.extra
        cost = trajectory_cost(states[0], controls[0], agent.goal, *weights)
        record = end.record(stage, time.perf_counter() - started)
        return AgentPlan(states[0], controls[0], mixing, cost, record)

    def _solve_active(self, G, h, gap, active, P, q, lbz, ubz, mixing_low, mixing_high, tie_break):
        """The QP over the rows ``G z (- gap mu) <= h`` / ``G z >= h`` of the ``active`` items (and, with
        variable ``mu``, their ``mu``)."""
        pattern, fixed, D = self._pattern, self.shape.corridor.fixed_mixing, self._D
        selected = np.flatnonzero(active[pattern.item])
        G, h, upper = G[selected], h[selected], pattern.upper[selected]
        nz = self.layout.size
        mu_items = np.zeros(0, dtype=int)
        if not fixed:
            G, mu_items = mixing_columns(G, gap[selected], pattern.mixing[selected])
            P = sp.block_diag([P, sp.csc_matrix((len(mu_items), len(mu_items)))], format="csc")
            q = np.concatenate([q, np.full(len(mu_items), tie_break)])
            D = sp.hstack([D, sp.csc_matrix((D.shape[0], len(mu_items)))], format="csc")
            lbz = np.concatenate([lbz, np.ravel(mixing_low)[mu_items]])
            ubz = np.concatenate([ubz, np.ravel(mixing_high)[mu_items]])
        h_l, h_u = row_bounds(h, upper)
        solution = self._qp.solve(P, q, D, np.zeros(D.shape[0]), G.tocsc(), h_l, h_u, lbz, ubz)
        z = solution.x[:nz]
        mu = np.array(mixing_low, dtype=float, copy=True)
        if not fixed:
            mu.reshape(-1)[mu_items] = solution.x[nz:]
        return z, mu, solution
