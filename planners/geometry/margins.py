"""The distances the stages keep, each written once (``r`` the agent radius, ``delta`` the
separation margin :attr:`planners.Problem.separation_margin`, ``rho_o`` an obstacle's radius).

- Stage 1 keeps two agents ``2r + delta`` apart and an agent ``rho_o + r + delta`` from an
  obstacle's centre, so the nominal trajectories satisfy the safety distances ``2r`` and
  ``rho_o + r`` strictly after solver tolerance;
- the corridors use the radius ``r_c = r + delta / 4``: two corridors are ``2r + delta/2`` apart,
  so executed trajectories clear ``2r`` after solver tolerance, and Stage 1's ``2r + delta`` still
  leaves the mixing bounds ``[r_c/d, 1 - r_c/d]`` a non-empty interval.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from planners.problem import Problem


def separation_distance(problem: Problem) -> float:
    """``2r + delta``: the distance Stage 1 keeps between two agents."""
    return 2 * problem.radius + problem.separation_margin


def inflation(problem: Problem) -> float:
    """``r + delta``: how far Stage 1 keeps an agent's centre beyond an obstacle's edge."""
    return problem.radius + problem.separation_margin


def obstacle_clearances(problem: Problem) -> np.ndarray:
    """``rho_o + r + delta`` of every obstacle: the distance Stage 1 keeps from its centre."""
    return np.array([o.radius + inflation(problem) for o in problem.obstacles])


def corridor_radius(problem: Problem) -> float:
    """``r_c = r + delta / 4``: the radius the corridor rows keep each agent's centre inside by."""
    return problem.radius + problem.separation_margin / 4


def corridor_gap(problem: Problem) -> float:
    """``2 r_c = 2r + delta / 2``: the nominal separation corridors need (``d_ij >= 2 r_c``)."""
    return 2 * problem.radius + problem.separation_margin / 2
