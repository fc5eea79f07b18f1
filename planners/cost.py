"""The quadratic trajectory cost ``J_i`` evaluated on numpy trajectories."""

from __future__ import annotations

import numpy as np


def trajectory_cost(
    states: np.ndarray, controls: np.ndarray, goal: np.ndarray, Q: np.ndarray, Qf: np.ndarray, R: np.ndarray
) -> float:
    """``J = sum_{k<T} (e_k' Q e_k + u_k' R u_k) + e_T' Qf e_T`` with ``e_k = x_k - goal``.

    Args:
        states: ``(T+1, 4)``; controls: ``(T, 2)``.
    """
    err = states - goal
    stage = np.einsum("ki,ij,kj->", err[:-1], Q, err[:-1]) + np.einsum("ki,ij,kj->", controls, R, controls)
    return float(stage + err[-1] @ Qf @ err[-1])
