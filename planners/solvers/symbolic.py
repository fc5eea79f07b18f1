"""CasADi building blocks shared by the NLP and the QPs: dynamics rows, Bezier points and the cost ``J_i``."""

from __future__ import annotations

import casadi as ca
import numpy as np

from planners.problem import Dynamics


def select(z: ca.SX, index: np.ndarray) -> ca.SX:
    """The entries ``z[index]`` as a column (index may have any shape; row-major order)."""
    return z[[int(v) for v in np.asarray(index).ravel()]]


def dynamics_rows(z: ca.SX, state_index: np.ndarray, control_index: np.ndarray, dynamics: Dynamics) -> ca.SX:
    """``x_{k+1} - A x_k - B u_k`` for every step of one agent (a column, zero when feasible)."""
    A, B = ca.DM(dynamics.A), ca.DM(dynamics.B)
    rows = []
    for k in range(control_index.shape[0]):
        x_k, x_next = select(z, state_index[k]), select(z, state_index[k + 1])
        rows.append(x_next - A @ x_k - B @ select(z, control_index[k]))
    return ca.vertcat(*rows)


def bezier_points(z: ca.SX, state_index: np.ndarray, k: int, dt: float) -> list[ca.SX]:
    """The control points ``p_k, p_k + dt/2 v_k, p_{k+1}`` of interval ``k`` of one agent (its
    position on the interval is the quadratic Bezier curve they span, :mod:`planners.geometry.bezier`)."""
    x_k = select(z, state_index[k])
    return [x_k[:2], x_k[:2] + 0.5 * dt * x_k[2:], select(z, state_index[k + 1, :2])]


def trajectory_cost_expr(
    z: ca.SX, state_index: np.ndarray, control_index: np.ndarray, goal: ca.SX, Q: ca.SX, Qf: ca.SX, R: ca.SX
) -> ca.SX:
    """``J = sum_{k<T} (e_k' Q e_k + u_k' R u_k) + e_T' Qf e_T``, ``e_k = x_k - goal``."""
    horizon = control_index.shape[0]
    total = 0
    for k in range(horizon):
        e_k = select(z, state_index[k]) - goal
        u_k = select(z, control_index[k])
        total += ca.bilin(Q, e_k, e_k) + ca.bilin(R, u_k, u_k)
    e_T = select(z, state_index[horizon]) - goal
    return total + ca.bilin(Qf, e_T, e_T)
