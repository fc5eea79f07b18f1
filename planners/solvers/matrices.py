"""The convex part of the central Stage-1 problem as sparse numbers (no symbolic build).

With ``z`` in :class:`planners.solvers.layout.TrajectoryLayout` order and a cost scale ``c``:

    c sum_i J_i(z) = 1/2 z'Pz + q'z + const,
    P = 2c blkdiag(Q~_i (states k < T), Qf~_i (k = T), R~_i (controls)),   q = -P [goal_i at the states]

and the dynamics ``x_{i,k+1} - A x_{i,k} - B u_{i,k} = 0`` are the rows ``D z = 0``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from planners.problem import AgentSpec, Dynamics
from planners.solvers.layout import TrajectoryLayout


def _blocks(rows: np.ndarray, cols: np.ndarray, block: np.ndarray) -> tuple[np.ndarray, ...]:
    """COO entries of ``block (r, c)`` placed at every ``rows (..., r) x cols (..., c)``."""
    shape = (*rows.shape, cols.shape[-1])
    r = np.broadcast_to(rows[..., :, None], shape)
    c = np.broadcast_to(cols[..., None, :], shape)
    return r.ravel(), c.ravel(), np.broadcast_to(block, shape).ravel()


def _csc(entries: list[tuple[np.ndarray, ...]], shape: tuple[int, int]) -> sp.csc_matrix:
    r, c, v = (np.concatenate(part) for part in zip(*entries, strict=True))
    matrix = sp.csc_matrix((v, (r, c)), shape=shape)
    matrix.eliminate_zeros()  # zero entries of the weights and of A, B
    return matrix


def cost_matrices(
    layout: TrajectoryLayout, agents: Sequence[AgentSpec], weights, scale: float
) -> tuple[sp.csc_matrix, np.ndarray]:
    """``(triu(P), q)`` of ``scale * sum_i J_i(z; weights_i)`` over ``agents`` (see the module docstring)."""
    s_idx, u_idx, T = layout.state_index, layout.control_index, layout.horizon
    entries, q = [], np.zeros(layout.size)
    for i, agent in enumerate(agents):
        Q, Qf, R = (2 * scale * np.asarray(w, dtype=float) for w in weights[i])
        for index, block in ((s_idx[i, :T], Q), (s_idx[i, T:], Qf), (u_idx[i], R)):
            entries.append(_blocks(index, index, block))
        q[s_idx[i, :T]] = -(Q @ agent.goal)
        q[s_idx[i, T]] = -(Qf @ agent.goal)
    return sp.triu(_csc(entries, (layout.size, layout.size)), format="csc"), q


def dynamics_matrix(layout: TrajectoryLayout, dynamics: Dynamics) -> sp.csc_matrix:
    """``D`` with ``D z = 0`` the dynamics ``x_{k+1} - A x_k - B u_k`` of every agent and step."""
    s_idx, u_idx = layout.state_index, layout.control_index
    n, T = layout.n_agents, layout.horizon
    row = np.arange(n * T * 4).reshape(n, T, 4)
    entries = [
        _blocks(row, s_idx[:, 1:], np.eye(4)),
        _blocks(row, s_idx[:, :-1], -np.asarray(dynamics.A)),
        _blocks(row, u_idx, -np.asarray(dynamics.B)),
    ]
    return _csc(entries, (n * T * 4, layout.size))
