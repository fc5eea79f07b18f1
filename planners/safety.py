"""Independent safety check of executed trajectories (pure numpy, no solver involved).

**At the samples.** Pairwise distance ``||p_i,k - p_j,k|| >= 2r``, obstacle clearance
``||p_i,k - c_o|| - rho_o >= r``, speed and control bounds, the dynamics residual, starts and
landing, each within ``tol``.

**Between the samples (continuous time).** Under the zero-order hold the double-integrator
position on ``t in [k dt, (k+1) dt]`` is exactly quadratic in time: with ``s = t/dt - k`` it is
the Bezier curve of degree 2 with control points

    P0 = p_k,    P1 = p_k + (dt/2) v_k,    P2 = p_{k+1}

(``P2 = p_k + dt v_k + dt^2/2 u_k`` up to the dynamics residual, which is checked too). The
difference of two such curves on the same interval, and a curve minus an obstacle centre, are
again quadratic Bezier curves (control points subtract). For every pair and interval we compute

- a **certified lower bound**: a Bezier curve lies in the convex hull of its control points, so
  the distance from the origin to the triangle ``hull(Q0, Q1, Q2)`` of the relative control
  points bounds the distance over the whole interval from below (no root finding involved);
- the **exact minimum** of ``||Q(s)||`` on ``[0, 1]``: ``||Q(s)||^2`` is a quartic, so its
  minimum is at an endpoint or at a root of the cubic derivative. The roots of the cubic's own
  derivative (a quadratic, closed form) split ``[0, 1]`` into at most three pieces on which the
  cubic is monotone; each sign change is bracketed and bisected to machine precision. Fully
  vectorized, about 5 microseconds per interval.

**Moving obstacles** (aircraft on known trajectories, :class:`planners.problem.MovingObstacle`)
are checked like another agent while they are in the airspace: ``||p_i,k - c_m,k|| >= 2r`` at
their steps and over their intervals (``min_moving_separation`` and its ``_continuous`` and
``_certified`` forms; inf without moving obstacles).

``min_separation_continuous`` and ``min_obstacle_clearance_continuous`` are the exact minima;
``*_certified`` the hull bounds (``certified <= continuous <= sampled`` always holds). The
continuous-time margins are always reported; they enter the verdict ``safe`` only with
``continuous=True`` (:func:`planners.run` passes ``MechanismOptions.continuous_safety``, which
defaults to ``inter_sample_safety``, itself ``True`` by default: the corridor QPs then enforce
inter-sample safety and the check holds them to it; ``inter_sample_safety=False`` is the paper's
sampled-only semantics).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.geometry.bezier import bezier_control_points, bezier_min_norm, hull_distance
from planners.geometry.traffic import moving_control_points, moving_positions
from planners.problem import Dynamics, Problem

SAFETY_TOLERANCE = 1e-6  # metres (and m/s, m/s^2): solver tolerance allowed on every check


@dataclass(frozen=True)
class SafetyReport:
    """Measured margins and the verdict.

    ``min_separation`` is ``min_{i<j,k} ||p_i,k - p_j,k||`` (required ``>= 2r``);
    ``min_obstacle_clearance`` is ``min_{i,o,k} ||p_i,k - c_o|| - rho_o`` (required ``>= r``).
    The ``*_continuous`` fields are the same minima over continuous time (exact for the double
    integrator), the ``*_certified`` fields their convex-hull lower bounds; ``continuous`` says
    whether the continuous-time margins were part of the verdict ``safe``.
    ``min_moving_separation`` (and its forms) is ``min ||p_i,k - c_m,k||`` against the moving
    obstacles while they are present (required ``>= 2r``; inf without any).
    """

    min_separation: float
    min_obstacle_clearance: float
    max_speed: float
    max_control: float
    dynamics_residual: float
    boundary_error: float
    safe: bool
    violations: tuple[str, ...]
    min_separation_continuous: float = float("nan")
    min_obstacle_clearance_continuous: float = float("nan")
    min_separation_certified: float = float("nan")
    min_obstacle_clearance_certified: float = float("nan")
    continuous: bool = False
    min_moving_separation: float = float("inf")
    min_moving_separation_continuous: float = float("inf")
    min_moving_separation_certified: float = float("inf")


def flight_limits(states: np.ndarray, controls: np.ndarray, dynamics: Dynamics) -> tuple[float, float, float]:
    """``(largest speed component, largest control, dynamics residual)`` of trajectories ``states
    (..., T+1, 4)`` and ``controls (..., T, 2)``, the residual ``max |x_{k+1} - A x_k - B u_k|``."""
    speed = float(np.abs(states[..., 2:]).max())
    control = float(np.abs(controls).max(initial=0.0))
    predicted = states[..., :-1, :] @ dynamics.A.T + controls @ dynamics.B.T
    return speed, control, float(np.abs(states[..., 1:, :] - predicted).max(initial=0.0))


def limit_violations(speed: float, control: float, residual: float, dynamics: Dynamics, tol: float) -> list[str]:
    """The flight-limit violations of a plan: largest speed component over ``v_max``, largest control
    over ``u_max``, dynamics residual over ``tol`` (written so that a NaN is a violation)."""
    violations = []
    if not speed <= dynamics.v_max + tol:
        violations.append(f"speed {speed:.6g} m/s > v_max = {dynamics.v_max:g}")
    if not control <= dynamics.u_max + tol:
        violations.append(f"control {control:.6g} > u_max = {dynamics.u_max:g}")
    if not residual <= tol:
        violations.append(f"dynamics residual {residual:.3g} > {tol:g}")
    return violations


def continuous_margins(problem: Problem, states: np.ndarray) -> tuple[float, float, float, float]:
    """``(min_separation, min_obstacle_clearance)`` over continuous time, exact, then their
    certified convex-hull lower bounds, for executed ``states (N, T+1, 4)`` (inf where there is
    no pair or no obstacle)."""
    ctrl = bezier_control_points(states, problem.dynamics.dt)  # (N, T, 3, 2)
    n = ctrl.shape[0]
    sep = sep_lb = clear = clear_lb = float("inf")
    if n >= 2 and ctrl.shape[1]:
        iu, ju = np.triu_indices(n, k=1)
        relative = ctrl[ju] - ctrl[iu]
        sep, sep_lb = float(bezier_min_norm(relative).min()), float(hull_distance(relative).min())
    if problem.obstacles and ctrl.shape[1]:
        centers = np.array([o.center for o in problem.obstacles])
        rho = np.array([o.radius for o in problem.obstacles])
        relative = ctrl[:, None] - centers[None, :, None, None, :]  # (N, n_obs, T, 3, 2)
        clear = float((bezier_min_norm(relative) - rho[None, :, None]).min())
        clear_lb = float((hull_distance(relative) - rho[None, :, None]).min())
    return sep, clear, sep_lb, clear_lb


def moving_margins(problem: Problem, states: np.ndarray) -> tuple[float, float, float]:
    """``(sampled, continuous, certified)`` minimum distance from the agents' ``states (N, T+1, 4)``
    to the moving obstacles while they are present (inf without moving obstacles)."""
    if not problem.moving_obstacles or not states.shape[0]:
        return float("inf"), float("inf"), float("inf")
    centres, present = moving_positions(problem)  # (M, T+1, 2)
    dist = np.linalg.norm(states[:, None, :, :2] - centres[None], axis=-1)  # (N, M, T+1)
    sampled = float(np.where(present[None], dist, np.inf).min())
    points, inside = moving_control_points(problem)  # (M, T, 3, 2), (M, T)
    relative = bezier_control_points(states, problem.dynamics.dt)[:, None] - points[None]  # (N, M, T, 3, 2)
    mask = np.broadcast_to(inside[None], relative.shape[:3])
    if not mask.any():
        return sampled, float("inf"), float("inf")
    chosen = relative[mask]
    return sampled, float(bezier_min_norm(chosen).min()), float(hull_distance(chosen).min())


# -- sampled geometry ------------------------------------------------------------------------------
def pairwise_min_distance(positions: np.ndarray) -> float:
    """``min_{i<j,k} ||p_i,k - p_j,k||`` over ``(N, T+1, 2)`` positions (inf for N < 2)."""
    n = positions.shape[0]
    if n < 2:
        return float("inf")
    iu, ju = np.triu_indices(n, k=1)
    return float(np.linalg.norm(positions[iu] - positions[ju], axis=-1).min())


def obstacle_clearance(problem: Problem, positions: np.ndarray) -> float:
    """``min ||p - c_o|| - rho_o`` (inf without obstacles)."""
    if not problem.obstacles:
        return float("inf")
    centers = np.array([o.center for o in problem.obstacles])
    rho = np.array([o.radius for o in problem.obstacles])
    dist = np.linalg.norm(positions[:, :, None, :] - centers[None, None], axis=-1) - rho
    return float(dist.min())


def check_safety(
    problem: Problem,
    states: np.ndarray,
    controls: np.ndarray,
    tol: float = SAFETY_TOLERANCE,
    continuous: bool = False,
) -> SafetyReport:
    """Check separation, obstacle clearance, bounds, dynamics, starts and landing.

    The continuous-time margins are always measured; with ``continuous=True`` they are part of
    the verdict (``>= 2r - tol`` and ``>= r - tol`` over every interval, not only at samples).
    """
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(controls))):
        nan = float("nan")
        return SafetyReport(
            nan, nan, nan, nan, nan, nan, False, ("trajectory contains NaN",), nan, nan, nan, nan, continuous,
            nan, nan, nan,
        )  # fmt: skip
    dyn, r = problem.dynamics, problem.radius
    positions = states[..., :2]
    min_sep = pairwise_min_distance(positions)
    clearance = obstacle_clearance(problem, positions)
    sep_c, clear_c, sep_lb, clear_lb = continuous_margins(problem, states)
    moving, moving_c, moving_lb = moving_margins(problem, states)
    max_speed, max_control, residual = flight_limits(states, controls, dyn)
    boundary = 0.0
    for i, agent in enumerate(problem.agents):
        boundary = max(boundary, float(np.abs(states[i, 0] - agent.x0).max()))
        boundary = max(boundary, float(np.abs(states[i, agent.landing_step :] - agent.goal).max()))
    violations = []
    if not min_sep >= 2 * r - tol:  # written so that a NaN margin is a violation
        violations.append(f"pairwise distance {min_sep:.6g} m < 2r = {2 * r:g} m")
    if not clearance >= r - tol:
        violations.append(f"obstacle clearance {clearance:.6g} m < r = {r:g} m")
    if continuous and not sep_c >= 2 * r - tol:
        violations.append(f"continuous-time pairwise distance {sep_c:.6g} m < 2r = {2 * r:g} m between samples")
    if continuous and not clear_c >= r - tol:
        violations.append(f"continuous-time obstacle clearance {clear_c:.6g} m < r = {r:g} m between samples")
    if not moving >= 2 * r - tol:
        violations.append(f"distance to a moving obstacle {moving:.6g} m < 2r = {2 * r:g} m")
    if continuous and not moving_c >= 2 * r - tol:
        violations.append(f"continuous-time distance to a moving obstacle {moving_c:.6g} m < 2r = {2 * r:g} m")
    violations += limit_violations(max_speed, max_control, residual, dyn, tol)
    if not boundary <= tol:
        violations.append(f"start/landing error {boundary:.3g} > {tol:g}")
    return SafetyReport(
        min_sep,
        clearance,
        max_speed,
        max_control,
        residual,
        boundary,
        not violations,
        tuple(violations),
        sep_c,
        clear_c,
        sep_lb,
        clear_lb,
        continuous,
        moving,
        moving_c,
        moving_lb,
    )
