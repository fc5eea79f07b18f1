"""Scenario generators injected into the environment (the MPE2 ``make_world`` /
``reset_world(world, np_random)`` abstraction).

``make_world()`` returns the template problem that fixes the agent count and the spaces;
``reset_world(world, np_random)`` returns the problem of the next allocation round.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

import planners
from aam_vcg_env import scenarios


class ScenarioGenerator(Protocol):
    """What the environment needs from a scenario source."""

    name: str

    def make_world(self) -> planners.Problem: ...

    def reset_world(self, world: planners.Problem, np_random: np.random.Generator) -> planners.Problem: ...


class FixedScenario:
    """The same problem every round (a named scenario, a file, or a given Problem)."""

    def __init__(self, problem: planners.Problem) -> None:
        self.problem = problem
        self.name = problem.name

    def make_world(self) -> planners.Problem:
        return self.problem

    def reset_world(self, world: planners.Problem, np_random: np.random.Generator) -> planners.Problem:
        return self.problem


class MonteCarloScenario:
    """A fresh draw of the paper's Monte Carlo sampler every round, from the episode RNG."""

    def __init__(self, n_agents: int = 3) -> None:
        self.n_agents = n_agents
        self.name = "paper-montecarlo"
        self._template = scenarios.sample(np.random.default_rng(0), n_agents=n_agents)

    def make_world(self) -> planners.Problem:
        return self._template

    def reset_world(self, world: planners.Problem, np_random: np.random.Generator) -> planners.Problem:
        return scenarios.sample(np_random, n_agents=self.n_agents)


def make_generator(scenario, n_agents: int | None = None) -> ScenarioGenerator:
    """A generator from the ``scenario`` config value (name, file, Problem or generator)."""
    if hasattr(scenario, "make_world") and hasattr(scenario, "reset_world"):
        return scenario
    if isinstance(scenario, planners.Problem):
        return FixedScenario(scenario)
    kwargs = {} if n_agents is None else {"n_agents": n_agents}
    if scenario == "paper-montecarlo":
        return MonteCarloScenario(**kwargs)
    if scenario == "paper-nominal" and kwargs:
        return FixedScenario(scenarios.paper_scaling(**kwargs))
    return FixedScenario(scenarios.get(scenario, **kwargs))
