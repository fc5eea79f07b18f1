"""Moving obstacles (:class:`planners.problem.MovingObstacle`) on the problem's grid of steps.

A moving obstacle ``m`` is in the airspace at steps ``k = 0..S_m`` (``S_m <= T``) and has left it
after. Each stage sees it through two arrays padded to the horizon, with a mask of presence:

- the centre ``c_m,k`` at every step ``k = 0..T`` (present where ``k <= S_m``);
- the control points ``C^0 = c_k, C^1 = c_k + dt/2 v_k, C^2 = c_{k+1}`` of every interval
  ``k = 0..T-1`` (present where ``k < S_m``: the whole interval lies in its time in the airspace).

Absent entries are zeros and masked out; every stage keeps an agent clear of it with the pairwise
margins (:mod:`planners.geometry.margins`), as it keeps two agents apart.
"""

from __future__ import annotations

import numpy as np

from planners.geometry.bezier import bezier_control_points
from planners.problem import Problem


def moving_steps(problem: Problem) -> tuple[int, ...]:
    """``S_m`` of every moving obstacle: the last step at which it is present (what a solver's shape
    depends on)."""
    return tuple(m.last_step for m in problem.moving_obstacles)


def moving_positions(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``(centres (M, T+1, 2), present (M, T+1))`` of the moving obstacles on the horizon."""
    T, count = problem.horizon, len(problem.moving_obstacles)
    centres, present = np.zeros((count, T + 1, 2)), np.zeros((count, T + 1), dtype=bool)
    for m, moving in enumerate(problem.moving_obstacles):
        steps = moving.last_step + 1
        centres[m, :steps] = moving.states[:, :2]
        present[m, :steps] = True
    return centres, present


def moving_control_points(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``(points (M, T, 3, 2), present (M, T))``: the Bezier control points of every interval of the
    moving obstacles on the horizon, and whether the obstacle is present over the interval."""
    T, count = problem.horizon, len(problem.moving_obstacles)
    points, present = np.zeros((count, T, 3, 2)), np.zeros((count, T), dtype=bool)
    for m, moving in enumerate(problem.moving_obstacles):
        intervals = moving.last_step
        points[m, :intervals] = bezier_control_points(moving.states, problem.dynamics.dt)
        present[m, :intervals] = True
    return points, present


#: the corridor rows carry the moving obstacles in blocks of this many (the last block filled with
#: absent rows), so that rounds of a stream with 1-4, 5-8, ... committed aircraft share one built
#: corridor and joint QP each instead of building one per count (a build costs about as much as the
#: solves of a round; an absent row costs the QP little)
MOVING_ROW_BLOCK = 4


def moving_row_count(problem: Problem) -> int:
    """The moving obstacles' rows in the corridors: their count rounded up to :data:`MOVING_ROW_BLOCK`."""
    count = len(problem.moving_obstacles)
    return -(-count // MOVING_ROW_BLOCK) * MOVING_ROW_BLOCK


def obstacle_count(problem: Problem) -> int:
    """The obstacles the corridor rows keep an agent clear of: the static discs, then the moving
    obstacles (:func:`moving_row_count` rows per step, zero where one is absent or a pad)."""
    return len(problem.obstacles) + moving_row_count(problem)
