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
from planners.cost import trajectory_cost
from planners.problem import AgentSpec, Dynamics
from planners.results import AgentPlan, SolveRecord
from planners.solvers.bounds import trajectory_bounds
from planners.solvers.layout import TrajectoryLayout
from planners.solvers.matrices import cost_matrices, dynamics_matrix
from planners.solvers.piqp_sparse import PiqpQP
from planners.solvers.settings import CORRIDOR_ADD_TOL, QP_PROFILES


@dataclass(frozen=True)
class ScreenedShape:
    """A :class:`CorridorShape` (its profile a PIQP one) solved with screened rows: the items with
    least slack at most ``screen_margin`` (m) at the guess start in the QP."""

    corridor: CorridorShape
    screen_margin: float


@dataclass(frozen=True, eq=False)
class _Rows:
    """Every row of one solve as ``G z <= h`` (pair rows, ``- gap mu`` on the left, or ``h`` moved by
    the fixed ``mu``) or ``G z >= h`` (obstacle rows): the row's ``item`` and, for a pair row, its
    mixing ``gap`` and the index of its ``mu`` in ``(n_others, T+1)`` order (-1: an obstacle row)."""

    G: sp.csr_matrix
    h: np.ndarray
    upper: np.ndarray  # True: G z - gap mu <= h; False: G z >= h
    gap: np.ndarray
    mixing: np.ndarray
    item: np.ndarray


def _status_name(piqp_status: str) -> str:
    """PIQP's status in the words of CasADi's PIQP interface (the symbolic QP's records):
    ``PIQP_MAX_ITER_REACHED`` is ``max iterations reached``, ``PIQP_PRIMAL_INFEASIBLE`` ``primal infeasible``."""
    if piqp_status == "PIQP_MAX_ITER_REACHED":
        return "max iterations reached"
    return piqp_status.removeprefix("PIQP_").lower().replace("_", " ")


def _at(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``values[index]``, 0 where ``index`` is -1 (an obstacle row has no ``mu``)."""
    return np.append(values, 0.0)[index]


class ScreenedCorridorQP:
    """The corridor QP of one shape with screened rows; :meth:`solve` as :meth:`CorridorQP.solve`."""

    def __init__(self, shape: ScreenedShape) -> None:
        corridor = shape.corridor
        profile = QP_PROFILES[corridor.profile]
        if profile.backend != "piqp":
            raise ValueError(f"profile: a screened corridor QP is solved by PIQP, got {corridor.profile!r}")
        if not shape.screen_margin >= 0.0:
            raise ValueError(f"screen_margin: expected a number >= 0, got {shape.screen_margin!r}")
        self.shape = shape
        self.layout = TrajectoryLayout(1, corridor.horizon)
        self._qp = PiqpQP(profile.piqp_settings(corridor.max_iter))
        self.rounds = 0  # check-and-add rounds over the life of this solver (profiling)

    def _rows(self, rows: CorridorData, mixing: np.ndarray | None) -> _Rows:
        """Every row of agent ``a`` in ``z``'s columns; ``mixing``: the fixed ``mu`` (None: variable)."""
        corridor = self.shape.corridor
        T, dt = corridor.horizon, corridor.dt
        s_idx = self.layout.state_index[0]
        n_b, n_o = corridor.n_others, corridor.n_obstacles
        n_items_b = n_b * (T + 1)  # items [b][k] first, then [o][k]
        parts = []  # (normals (R, 2), columns of p (R, 2), columns of v (R, 2) or None, h, upper, gap, mixing, item)
        k = np.arange(T + 1)
        bk = np.arange(n_items_b).reshape(n_b, T + 1)
        ok = n_items_b + np.arange(n_o * (T + 1)).reshape(n_o, T + 1)
        pos = s_idx[k, :2]
        parts.append((rows.normal, np.broadcast_to(pos, (n_b, T + 1, 2)), None, rows.offset, True, rows.gap, bk, bk))
        minus_one = np.full((n_o, T + 1), -1)
        obstacle_pos = np.broadcast_to(pos, (n_o, T + 1, 2))
        parts.append(
            (
                rows.obstacle_normal,
                obstacle_pos,
                None,
                rows.obstacle_offset,
                False,
                np.zeros((n_o, T + 1)),
                minus_one,
                ok,
            )
        )
        if corridor.inter_sample:
            if rows.interval_normal is None:
                raise ValueError("this corridor QP has inter-sample rows: the halfspaces need nominal states")
            i = np.arange(T)
            points = [(s_idx[i, :2], None), (s_idx[i, :2], s_idx[i, 2:]), (s_idx[i + 1, :2], None)]
            for m, (p_cols, v_cols) in enumerate(points):
                v = None if v_cols is None else np.broadcast_to(v_cols, (n_b, T, 2))
                parts.append((
                    rows.interval_normal, np.broadcast_to(p_cols, (n_b, T, 2)), v, rows.interval_offset[..., m],
                    True, rows.interval_gap[..., m], bk[:, :T], bk[:, :T],
                ))  # fmt: skip
                v = None if v_cols is None else np.broadcast_to(v_cols, (n_o, T, 2))
                parts.append((
                    rows.interval_obstacle_normal, np.broadcast_to(p_cols, (n_o, T, 2)), v,
                    rows.interval_obstacle_offset[..., m], False, np.zeros((n_o, T)), minus_one[:, :T], ok[:, :T],
                ))  # fmt: skip
        normals, cols, values, h, upper, gap, mix, item = [], [], [], [], [], [], [], []
        for normal, p_cols, v_cols, offset, is_upper, gaps, mixing_index, items in parts:
            count = normal.shape[0] * normal.shape[1]
            if count == 0:
                continue
            normal = normal.reshape(count, 2)
            c = [p_cols.reshape(count, 2)]
            val = [normal]
            if v_cols is not None:
                c.append(v_cols.reshape(count, 2))
                val.append(0.5 * dt * normal)
            cols.append(np.concatenate(c, axis=1))
            values.append(np.concatenate(val, axis=1))
            normals.append(count)
            h.append(np.ravel(offset))
            upper.append(np.full(count, is_upper))
            gap.append(np.ravel(gaps))
            mix.append(np.ravel(mixing_index))
            item.append(np.ravel(items))
        if not normals:
            empty = np.zeros(0)
            G = sp.csr_matrix((0, self.layout.size))
            return _Rows(G, empty, empty.astype(bool), empty, empty.astype(int), empty.astype(int))
        counts = np.array(normals)
        width = [c.shape[1] for c in cols]
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        r = np.concatenate([np.repeat(np.arange(n), w) + s for n, w, s in zip(counts, width, starts, strict=True)])
        G = sp.csr_matrix(
            (np.concatenate([v.ravel() for v in values]), (r, np.concatenate([c.ravel() for c in cols]))),
            shape=(int(counts.sum()), self.layout.size),
        )
        h, gap, mix = np.concatenate(h), np.concatenate(gap), np.concatenate(mix)
        if mixing is not None:  # mu fixed: n'P <= s - r_c + gap mu
            h = h + gap * _at(np.ravel(mixing), mix)
        return _Rows(G, h, np.concatenate(upper), gap, mix, np.concatenate(item))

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
        D = dynamics_matrix(layout, dynamics)
        table = self._rows(rows, mixing_low if fixed else None)
        low = np.ravel(mixing_low)
        # each row's slack at mu = mu_lo (variable mu) or the fixed mu, >= 0 where it holds
        mu_term = np.zeros(len(table.h)) if fixed else table.gap * _at(low, table.mixing)
        sign = np.where(table.upper, 1.0, -1.0)

        def slack(z: np.ndarray) -> np.ndarray:
            return sign * (table.h + mu_term - table.G @ z)

        z_guess = np.clip(layout.pack(guess_states[None], guess_controls[None]), lbz, ubz)
        n_items = (corridor.n_others + corridor.n_obstacles) * (T + 1)
        active = np.zeros(n_items, dtype=bool)
        np.logical_or.at(active, table.item, slack(z_guess) <= self.shape.screen_margin)
        n_mu = max(low.size, 1)
        solves = iterations = 0
        self._qp.reset()  # a solve never depends on the solves before it
        while True:
            z, mu, solution = self._solve_active(
                table, active, P, q, D, lbz, ubz, mixing_low, mixing_high, tie_break / n_mu
            )
            solves, iterations = solves + 1, iterations + solution.iterations
            if not solution.solved:
                break
            left_out = ~active[table.item]
            violated = left_out & (slack(z) < -CORRIDOR_ADD_TOL)
            if not violated.any():
                break
            active[table.item[violated]] = True
        self.rounds += solves
        states, controls = layout.split(z)
        mixing = mixing_low.copy() if fixed else mu
        cost = trajectory_cost(states[0], controls[0], agent.goal, *weights)
        status = _status_name(solution.status) + (f" ({solves} QPs)" if solves > 1 else "")
        record = SolveRecord(stage, solution.solved, status, iterations, time.perf_counter() - started)
        return AgentPlan(states[0], controls[0], mixing, cost, record)

    def _solve_active(self, table: _Rows, active, P, q, D, lbz, ubz, mixing_low, mixing_high, tie_break):
        """The QP over the rows of the ``active`` items (and, with variable ``mu``, their ``mu``)."""
        fixed = self.shape.corridor.fixed_mixing
        selected = np.flatnonzero(active[table.item])
        G = table.G[selected]
        h, upper = table.h[selected], table.upper[selected]
        nz = self.layout.size
        mu_items = np.zeros(0, dtype=int)
        if not fixed:
            mu_rows = table.mixing[selected]
            mu_items = np.unique(mu_rows[mu_rows >= 0])
            column = np.searchsorted(mu_items, np.maximum(mu_rows, 0))
            pair = np.flatnonzero(mu_rows >= 0)
            mu_part = sp.csr_matrix(
                (-table.gap[selected][pair], (pair, column[pair])), shape=(len(selected), len(mu_items))
            )
            G = sp.hstack([G, mu_part], format="csr")
            P = sp.block_diag([P, sp.csc_matrix((len(mu_items), len(mu_items)))], format="csc")
            q = np.concatenate([q, np.full(len(mu_items), tie_break)])
            D = sp.hstack([D, sp.csc_matrix((D.shape[0], len(mu_items)))], format="csc")
            lbz = np.concatenate([lbz, np.ravel(mixing_low)[mu_items]])
            ubz = np.concatenate([ubz, np.ravel(mixing_high)[mu_items]])
        h_l = np.where(upper, -np.inf, h)
        h_u = np.where(upper, h, np.inf)
        solution = self._qp.solve(P, q, D, np.zeros(D.shape[0]), G.tocsc(), h_l, h_u, lbz, ubz)
        z = solution.x[:nz]
        mu = np.array(mixing_low, dtype=float, copy=True)
        if not fixed:
            mu.reshape(-1)[mu_items] = solution.x[nz:]
        return z, mu, solution
