"""An exact continuous-time distance between two zero-order-hold trajectories, written for the tests
(numpy's polynomial roots; it shares no code with :mod:`planners.geometry.bezier`)."""

from __future__ import annotations

import numpy as np


def exact_distance(a: np.ndarray, b: np.ndarray, dt: float) -> float:
    """``min_t ||p_a(t) - p_b(t)||`` of two trajectories ``(T+1, 4)`` on the same steps.

    On each interval the relative position is ``q(s) = q_k + s dt w_k + s^2 (q_{k+1} - q_k - dt w_k)``
    (``w`` the relative velocity, ``s in [0, 1]``), and ``|q|^2`` is smallest at an end or at a root
    of its cubic derivative."""
    q, w = b[:, :2] - a[:, :2], b[:, 2:] - a[:, 2:]
    best = float(np.linalg.norm(q, axis=1).min())
    for k in range(len(q) - 1):
        c0, c1 = q[k], dt * w[k]
        c2 = q[k + 1] - q[k] - c1
        deriv = [4 * c2 @ c2, 6 * c1 @ c2, 2 * c1 @ c1 + 4 * c0 @ c2, 2 * c0 @ c1]
        roots = np.roots(deriv) if np.any(deriv) else []
        for s in [float(s.real) for s in roots if abs(s.imag) < 1e-12 and 0 < s.real < 1]:
            best = min(best, float(np.linalg.norm(c0 + s * c1 + s * s * c2)))
    return best
