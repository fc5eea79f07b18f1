"""``compact``: a small, fast scenario for tests and quick experiments (not from the paper)."""

from __future__ import annotations

import numpy as np

from planners.errors import ValidationError
from planners.problem import AgentSpec, Obstacle, Problem
from planners.scenarios.paper import NOMINAL_Q, NOMINAL_R, PAPER_DYNAMICS, PAPER_RADIUS


def compact(n_agents: int = 2) -> Problem:
    """A small, fast scenario for tests and quick experiments (not from the paper).

    A 12 m approach through a tunnel of two 2 m disc walls at ``(0, +-2.5)`` (opening half
    width 0.5 m), starts at ``x = 6`` and goals at ``x = -6`` with ``y`` spaced 1.2 m apart and
    reversed, landing steps ``30 + 5 (N - 1 - i)``, nominal weights. A full P4 run of the
    two-agent case takes a fraction of a second.
    """
    if not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
        raise ValidationError("n_agents", f"must be an integer >= 1, got {n_agents!r}")
    ys = 1.2 * ((n_agents - 1) / 2 - np.arange(n_agents))
    agents = tuple(
        AgentSpec(
            x0=[6.0, ys[i], 0.0, 0.0],
            goal=[-6.0, -ys[i], 0.0, 0.0],
            landing_step=30 + 5 * (n_agents - 1 - i),
            Q=NOMINAL_Q,
            Qf=NOMINAL_Q,
            R=NOMINAL_R,
        )
        for i in range(n_agents)
    )
    walls = (Obstacle(center=(0.0, 2.5), radius=2.0), Obstacle(center=(0.0, -2.5), radius=2.0))
    return Problem(
        agents=agents, dynamics=PAPER_DYNAMICS, radius=PAPER_RADIUS, obstacles=walls, name=f"compact-{n_agents}"
    )
