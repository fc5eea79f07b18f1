"""The whole stream's safety check, independent of every solver (geometry only, like
:mod:`planners.safety`).

Every aircraft that flew is a :class:`planners.streams.rounds.Flight`: its executed states from its
entry step ``e_i`` to its landing step ``l_i`` (global steps); it is in the airspace on
``[e_i dt, l_i dt]``. For every pair whose times overlap, committed or not, allocated in one round or
in two, the check measures ``||p_i - p_j||`` at the common samples and its exact minimum over every
common interval (the relative quadratic Bezier curve, :func:`planners.geometry.bezier.bezier_min_norm`),
and the hull bound beside it; every flight's clearance from the walls likewise, and its speed and
control bounds and dynamics residual. The stream is safe when every pair keeps ``2r``, every flight
``r`` from every wall (both within :data:`planners.safety.SAFETY_TOLERANCE`, between the samples
too), and the bounds and dynamics hold.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.geometry.bezier import bezier_control_points, bezier_min_norm, hull_distance
from planners.problem import Dynamics, Obstacle
from planners.safety import SAFETY_TOLERANCE, flight_limits, limit_violations


@dataclass(frozen=True)
class StreamSafety:
    """The stream's margins (m) and verdict. ``worst_pair`` is the pair (aircraft indices) with the
    smallest continuous-time distance (``None`` when no two flights overlap in time)."""

    min_separation: float
    min_separation_continuous: float
    min_separation_certified: float
    min_obstacle_clearance: float
    min_obstacle_clearance_continuous: float
    max_speed: float
    max_control: float
    dynamics_residual: float
    pairs_checked: int
    worst_pair: tuple[int, int] | None
    safe: bool
    violations: tuple[str, ...]

    def to_dict(self) -> dict:
        return {
            "min_separation": self.min_separation,
            "min_separation_continuous": self.min_separation_continuous,
            "min_separation_certified": self.min_separation_certified,
            "min_obstacle_clearance": self.min_obstacle_clearance,
            "min_obstacle_clearance_continuous": self.min_obstacle_clearance_continuous,
            "max_speed": self.max_speed,
            "max_control": self.max_control,
            "dynamics_residual": self.dynamics_residual,
            "pairs_checked": self.pairs_checked,
            "worst_pair": None if self.worst_pair is None else list(self.worst_pair),
            "safe": self.safe,
            "violations": list(self.violations),
        }


def certify_flights(
    flights: Sequence,
    dynamics: Dynamics,
    radius: float,
    obstacles: Sequence[Obstacle] = (),
    tol: float = SAFETY_TOLERANCE,
) -> StreamSafety:
    """Check ``flights`` (each with ``aircraft``, ``entry``, ``states (L+1, 4)``, ``controls (L, 2)``)
    against each other, the ``obstacles`` and the bounds (module docstring)."""
    dt, r = dynamics.dt, radius
    sep = sep_c = sep_lb = clear = clear_c = np.inf
    speed = control = residual = 0.0
    worst, pairs, violations = None, 0, []
    for f in flights:
        if not (np.all(np.isfinite(f.states)) and np.all(np.isfinite(f.controls))):
            violations.append(f"aircraft {f.aircraft}: trajectory contains NaN")
            continue
        limits = flight_limits(f.states, f.controls, dynamics)
        speed, control, residual = (max(a, b) for a, b in zip((speed, control, residual), limits, strict=True))
        for o in obstacles:
            clear = min(clear, float((np.linalg.norm(f.states[:, :2] - o.center, axis=-1) - o.radius).min()))
            points = bezier_control_points(f.states, dt) - o.center
            clear_c = min(clear_c, float((bezier_min_norm(points) - o.radius).min(initial=np.inf)))
    for a in range(len(flights)):
        for b in range(a + 1, len(flights)):
            fa, fb = flights[a], flights[b]
            start, end = max(fa.entry, fb.entry), min(fa.entry + len(fa.states), fb.entry + len(fb.states)) - 1
            if end < start:
                continue  # never in the airspace together
            pairs += 1
            pa, pb = fa.states[start - fa.entry : end - fa.entry + 1], fb.states[start - fb.entry : end - fb.entry + 1]
            sep = min(sep, float(np.linalg.norm(pa[:, :2] - pb[:, :2], axis=-1).min()))
            if end > start:
                relative = bezier_control_points(pb, dt) - bezier_control_points(pa, dt)
                exact = float(bezier_min_norm(relative).min())
                sep_lb = min(sep_lb, float(hull_distance(relative).min()))
                if exact < sep_c:
                    sep_c, worst = exact, (fa.aircraft, fb.aircraft)
    if not sep >= 2 * r - tol:
        violations.append(f"pairwise distance {sep:.6g} m < 2r = {2 * r:g} m at a sample")
    if not sep_c >= 2 * r - tol:
        violations.append(f"pairwise distance {sep_c:.6g} m < 2r = {2 * r:g} m between samples (aircraft {worst})")
    if not min(clear, clear_c) >= r - tol:
        violations.append(f"wall clearance {min(clear, clear_c):.6g} m < r = {r:g} m")
    violations += limit_violations(speed, control, residual, dynamics, tol)
    return StreamSafety(
        float(sep), float(sep_c), float(sep_lb), float(clear), float(clear_c), speed, control, residual, pairs, worst,
        not violations, tuple(violations),
    )  # fmt: skip
