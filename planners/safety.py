"""Independent safety check of executed trajectories (pure numpy, no solver involved)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.problem import Problem

SAFETY_TOLERANCE = 1e-6  # metres (and m/s, m/s^2): solver tolerance allowed on every check


@dataclass(frozen=True)
class SafetyReport:
    """Measured margins and the verdict.

    ``min_separation`` is ``min_{i<j,k} ||p_i,k - p_j,k||`` (required ``>= 2r``);
    ``min_obstacle_clearance`` is ``min_{i,o,k} ||p_i,k - c_o|| - rho_o`` (required ``>= r``).
    """

    min_separation: float
    min_obstacle_clearance: float
    max_speed: float
    max_control: float
    dynamics_residual: float
    boundary_error: float
    safe: bool
    violations: tuple[str, ...]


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
    problem: Problem, states: np.ndarray, controls: np.ndarray, tol: float = SAFETY_TOLERANCE
) -> SafetyReport:
    """Check separation, obstacle clearance, bounds, dynamics, starts and landing."""
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(controls))):
        nan = float("nan")
        return SafetyReport(nan, nan, nan, nan, nan, nan, False, ("trajectory contains NaN",))
    dyn, r = problem.dynamics, problem.radius
    positions = states[..., :2]
    min_sep = pairwise_min_distance(positions)
    clearance = obstacle_clearance(problem, positions)
    max_speed = float(np.abs(states[..., 2:]).max())
    max_control = float(np.abs(controls).max()) if controls.size else 0.0
    predicted = states[:, :-1] @ dyn.A.T + controls @ dyn.B.T
    residual = float(np.abs(states[:, 1:] - predicted).max()) if controls.size else 0.0
    boundary = 0.0
    for i, agent in enumerate(problem.agents):
        boundary = max(boundary, float(np.abs(states[i, 0] - agent.x0).max()))
        boundary = max(boundary, float(np.abs(states[i, agent.landing_step :] - agent.goal).max()))
    violations = []
    if min_sep < 2 * r - tol:
        violations.append(f"pairwise distance {min_sep:.6g} m < 2r = {2 * r:g} m")
    if clearance < r - tol:
        violations.append(f"obstacle clearance {clearance:.6g} m < r = {r:g} m")
    if max_speed > dyn.v_max + tol:
        violations.append(f"speed {max_speed:.6g} m/s > v_max = {dyn.v_max:g}")
    if max_control > dyn.u_max + tol:
        violations.append(f"control {max_control:.6g} > u_max = {dyn.u_max:g}")
    if residual > tol:
        violations.append(f"dynamics residual {residual:.3g} > {tol:g}")
    if boundary > tol:
        violations.append(f"start/landing error {boundary:.3g} > {tol:g}")
    return SafetyReport(
        min_sep, clearance, max_speed, max_control, residual, boundary, not violations, tuple(violations)
    )
