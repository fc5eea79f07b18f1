"""Scenario generators injected into the environment (the MPE2 ``make_world`` /
``reset_world(world, np_random)`` abstraction).

``make_world()`` returns the template problem that fixes the agent count and the spaces;
``reset_world(world, np_random)`` returns the problem of the next allocation round. The
scenario classes of :mod:`planners.scenarios` are generators; :func:`make_generator` picks one
from the ``scenario`` config value.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

import planners
from planners import scenarios
from planners.scenarios import FixedScenario
from planners.scenarios import PaperMonteCarlo as MonteCarloScenario

__all__ = ["FixedScenario", "MonteCarloScenario", "ScenarioGenerator", "make_generator"]


class ScenarioGenerator(Protocol):
    """What the environment needs from a scenario source."""

    name: str

    def make_world(self) -> planners.Problem: ...

    def reset_world(self, world: planners.Problem, np_random: np.random.Generator) -> planners.Problem: ...


def make_generator(scenario, n_agents: int | None = None) -> ScenarioGenerator:
    """A generator from the ``scenario`` config value (name, file, Problem or generator)."""
    if hasattr(scenario, "make_world") and hasattr(scenario, "reset_world"):
        return scenario
    if isinstance(scenario, planners.Problem):
        return FixedScenario(scenario)
    kwargs = {} if n_agents is None else {"n_agents": n_agents}
    if scenario == "paper-nominal" and kwargs:
        scenario = "paper-scaling"  # the nominal case is the scaling family at N = 3
    return scenarios.make(scenario, **kwargs)
