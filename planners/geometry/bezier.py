"""Quadratic Bezier curves of the double integrator and the geometry of their control points.

Under the zero-order hold the position on ``t in [k dt, (k+1) dt]`` is exactly quadratic in time:
with ``s = t/dt - k`` it is the Bezier curve of degree 2 with control points

    P0 = p_k,    P1 = p_k + (dt/2) v_k,    P2 = p_{k+1}

and the difference of two such curves, or a curve minus an obstacle centre, is again one. A curve
lies in the convex hull of its control points, so the distance from the origin to the triangle
``hull(Q0, Q1, Q2)`` bounds ``||Q(s)||`` from below, and the direction of the hull's closest point
is the single direction that separates the whole curve best (:func:`separating_direction`). The
exact minimum of ``||Q(s)||`` is :func:`bezier_min_norm`.
"""

from __future__ import annotations

import numpy as np

_BISECTIONS = 60  # halves [0, 1] down to 1e-18: the exact minimum to machine precision


def bezier_control_points(states: np.ndarray, dt: float) -> np.ndarray:
    """``(..., T, 3, 2)`` control points ``(p_k, p_k + dt/2 v_k, p_{k+1})`` of every interval of
    ``states (..., T+1, 4)``."""
    p, v = states[..., :2], states[..., 2:]
    return np.stack([p[..., :-1, :], p[..., :-1, :] + 0.5 * dt * v[..., :-1, :], p[..., 1:, :]], axis=-2)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", x, y)


def _cross(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0]


def _segment_closest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The point of the segment ``[a, b]`` closest to the origin (batched ``(..., 2)``)."""
    d = b - a
    dd = _dot(d, d)
    t = np.clip(np.where(dd > 0, -_dot(a, d) / np.where(dd > 0, dd, 1.0), 0.0), 0.0, 1.0)
    return a + t[..., None] * d


def _hull_candidates(ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(edges, norms, inside)``: each edge's point closest to the origin ``(..., 3, 2)``, their
    norms ``(..., 3)`` and whether the origin lies inside the triangle ``hull(Q0, Q1, Q2)``."""
    with np.errstate(over="ignore", invalid="ignore"):
        q0, q1, q2 = ctrl[..., 0, :], ctrl[..., 1, :], ctrl[..., 2, :]
        edges = np.stack([_segment_closest(q0, q1), _segment_closest(q1, q2), _segment_closest(q2, q0)], axis=-2)
        norms = np.linalg.norm(edges, axis=-1)
        c0, c1, c2 = _cross(q1 - q0, -q0), _cross(q2 - q1, -q1), _cross(q0 - q2, -q2)
        same_side = ((c0 >= 0) & (c1 >= 0) & (c2 >= 0)) | ((c0 <= 0) & (c1 <= 0) & (c2 <= 0))
        inside = same_side & (_cross(q1 - q0, q2 - q0) != 0)
    return edges, norms, inside


def hull_closest_point(ctrl: np.ndarray) -> np.ndarray:
    """The point of the triangle ``hull(Q0, Q1, Q2)`` closest to the origin, ``ctrl (..., 3, 2)``
    (zero when the origin is inside). Its direction ``n`` maximizes ``min_m n'Q^m`` over unit
    vectors, and that maximum is :func:`hull_distance`: the best single separating direction."""
    edges, norms, inside = _hull_candidates(ctrl)
    best = np.take_along_axis(edges, np.argmin(norms, axis=-1)[..., None, None], axis=-2)[..., 0, :]
    return np.where(inside[..., None], 0.0, best)


def separating_direction(ctrl: np.ndarray) -> np.ndarray:
    """Unit ``n`` maximizing ``min_m n'Q^m`` for the control points ``ctrl (..., 3, 2)`` of relative
    curves: the direction of the hull's point closest to the origin (the curve's midpoint direction
    where the origin is inside the hull, i.e. where no direction separates).

    Of the three edges' closest points it takes the direction with the largest ``min_m n'Q^m``
    (the closest point's, by the separating-hyperplane theorem), not the smallest norm: two
    points whose norms tie in floating point can differ in direction (e.g. a vertex ``(1e-8, 1)``
    and an edge point ``(0, 1)``), and only the objective tells them apart."""
    edges, norms, inside = _hull_candidates(ctrl)
    with np.errstate(over="ignore", invalid="ignore"):
        units = edges / np.where(norms > 0, norms, 1.0)[..., None]
        scores = np.einsum("...md,...ed->...em", ctrl, units).min(axis=-1)  # min_m n_e'Q^m per edge e
        best = np.take_along_axis(units, np.argmax(scores, axis=-1)[..., None, None], axis=-2)[..., 0, :]
    separates = (~inside & (norms.min(axis=-1) > 0))[..., None]  # the hull's closest point is not 0
    mid = (ctrl[..., 0, :] + 2 * ctrl[..., 1, :] + ctrl[..., 2, :]) / 4
    mid_length = np.linalg.norm(mid, axis=-1, keepdims=True)
    fallback = mid / np.where(mid_length > 0, mid_length, 1.0)
    return np.where(separates, best, fallback)


def hull_distance(ctrl: np.ndarray) -> np.ndarray:
    """Distance from the origin to the triangle ``hull(Q0, Q1, Q2)``, ``ctrl (..., 3, 2)``.

    A lower bound on ``min_s ||Q(s)||`` for the Bezier curve with these control points.
    Degenerate (collinear) triangles are the union of their edges.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return np.linalg.norm(hull_closest_point(ctrl), axis=-1)


def bezier_min_norm(ctrl: np.ndarray) -> np.ndarray:
    """Exact ``min_{s in [0,1]} ||Q(s)||`` of quadratic Bezier curves, ``ctrl (..., 3, 2)``.

    ``Q(s) = a + b s + c s^2`` with ``a = Q0``, ``b = 2 (Q1 - Q0)``, ``c = Q0 - 2 Q1 + Q2``;
    ``g(s) = (d/ds ||Q||^2) / 2`` is a cubic. Its critical points (roots of a quadratic, closed
    form) split ``[0, 1]`` into monotone pieces; every piece where ``g`` goes from ``<= 0`` to
    ``>= 0`` holds one local minimum, found by bisection. The result is the least of those and
    of the endpoints (and the piece boundaries).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # overflow (positions ~1e154) gives inf, not a warning
        return _bezier_min_norm(ctrl)


def _bezier_min_norm(ctrl: np.ndarray) -> np.ndarray:
    q0, q1, q2 = ctrl[..., 0, :], ctrl[..., 1, :], ctrl[..., 2, :]
    a, b, c = q0, 2.0 * (q1 - q0), q0 - 2.0 * q1 + q2
    g0, g1, g2, g3 = _dot(a, b), _dot(b, b) + 2.0 * _dot(a, c), 3.0 * _dot(b, c), 2.0 * _dot(c, c)

    def g(s):
        return g0 + s * (g1 + s * (g2 + s * g3))

    def norm(s):
        return np.linalg.norm(a + s[..., None] * b + (s * s)[..., None] * c, axis=-1)

    # roots of g'(s) = g1 + 2 g2 s + 3 g3 s^2, by the cancellation-free quadratic formula
    qa, qb, qc = 3.0 * g3, 2.0 * g2, g1
    disc = qb * qb - 4.0 * qa * qc
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        q = -0.5 * (qb + np.where(qb >= 0, root, -root))
        roots = np.stack([q / qa, qc / q], axis=-1)
    roots = np.sort(np.where(np.isfinite(roots) & (roots > 0) & (roots < 1), roots, 1.0), axis=-1)
    zeros, ones = np.zeros_like(g0), np.ones_like(g0)
    edges = np.stack([zeros, roots[..., 0], roots[..., 1], ones], axis=-1)
    best = np.minimum(norm(zeros), norm(ones))
    for piece in range(3):
        lo, hi = edges[..., piece], edges[..., piece + 1]
        best = np.minimum(best, norm(lo))
        bracket = (g(lo) <= 0) & (g(hi) >= 0)
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            left = g(mid) <= 0
            lo, hi = np.where(left, mid, lo), np.where(left, hi, mid)
        best = np.where(bracket, np.minimum(best, norm(0.5 * (lo + hi))), best)
    return best
