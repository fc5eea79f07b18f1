"""``compact``: a small, fast scenario for tests and quick experiments (not from the paper)."""

from __future__ import annotations

from planners.problem import Obstacle, Problem
from planners.scenarios.paper import check_agent_count, column_problem


def compact(n_agents: int = 2) -> Problem:
    """A small, fast scenario for tests and quick experiments (not from the paper).

    A 12 m approach through a tunnel of two 2 m disc walls at ``(0, +-2.5)`` (opening half
    width 0.5 m), starts at ``x = 6`` and goals at ``x = -6`` with ``y`` spaced 1.2 m apart and
    reversed, landing steps ``30 + 5 (N - 1 - i)``, nominal weights. A full P4 run of the
    two-agent case takes a fraction of a second.
    """
    check_agent_count(n_agents)
    walls = (Obstacle(center=(0.0, 2.5), radius=2.0), Obstacle(center=(0.0, -2.5), radius=2.0))
    steps = [30 + 5 * (n_agents - 1 - i) for i in range(n_agents)]
    return column_problem(n_agents, 1.2, 6.0, -6.0, steps, walls, f"compact-{n_agents}")
