"""The scenario registry: one class per scenario family, in the MPE2 ``make_world`` / ``reset_world`` spirit.

A scenario's ``make_world()`` returns the template problem (it fixes the agent count, hence the
environment's spaces); ``reset_world(world, np_random)`` returns the problem of the next allocation
round. Fixed scenarios return the same problem every round; ``paper-montecarlo`` draws a fresh one
from the round's generator. :func:`make` builds a scenario by name (or from a file) and :func:`get`
returns its problem: the environment's generators, the studies and the tests all ask here.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import numpy as np

from planners.errors import ValidationError
from planners.problem import Problem
from planners.scenarios.compact import compact
from planners.scenarios.files import is_scenario_file, load
from planners.scenarios.paper import paper_nominal, paper_scaling, sample, seeded_rng


class Scenario:
    """A scenario source: ``make_world()`` (the template) and ``reset_world(world, np_random)``."""

    name: str = ""

    def make_world(self) -> Problem:
        raise NotImplementedError

    def reset_world(self, world: Problem, np_random: np.random.Generator) -> Problem:
        return world


class FixedScenario(Scenario):
    """The same problem every round (a named scenario, a file, or a given Problem)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.name = problem.name

    def make_world(self) -> Problem:
        return self.problem

    def reset_world(self, world: Problem, np_random: np.random.Generator) -> Problem:
        return self.problem


class PaperNominal(FixedScenario):
    """``paper-nominal``: the paper's three-agent landing case."""

    def __init__(self) -> None:
        super().__init__(paper_nominal())


class PaperScaling(FixedScenario):
    """``paper-scaling`` (``n_agents``, also written ``paper-scaling-5``): the N-agent family."""

    def __init__(self, n_agents: int = 3) -> None:
        super().__init__(paper_scaling(n_agents))


class Compact(FixedScenario):
    """``compact`` (``n_agents``): the small test scenario."""

    def __init__(self, n_agents: int = 2) -> None:
        super().__init__(compact(n_agents))


class PaperMonteCarlo(Scenario):
    """``paper-montecarlo`` (``seed``, ``n_agents``): the template is the draw of ``default_rng(seed)``;
    every round draws a fresh scenario from the round's generator."""

    name = "paper-montecarlo"

    def __init__(self, seed: int = 0, n_agents: int = 3) -> None:
        self.seed = seed
        self.n_agents = n_agents
        self._template = sample(seeded_rng(seed), n_agents=n_agents)

    def make_world(self) -> Problem:
        return self._template

    def reset_world(self, world: Problem, np_random: np.random.Generator) -> Problem:
        return sample(np_random, n_agents=self.n_agents)


#: scenario name -> scenario class (keyword arguments of its constructor: ``seed``, ``n_agents``)
REGISTRY: dict[str, type[Scenario]] = {
    "paper-nominal": PaperNominal,
    "paper-montecarlo": PaperMonteCarlo,
    "paper-scaling": PaperScaling,
    "compact": Compact,
}


def names() -> tuple[str, ...]:
    return tuple(REGISTRY)


def parse_name(name: str) -> tuple[str, dict[str, Any]] | None:
    """``(registered name, keyword arguments)`` of a scenario name, or None (not a name: a file?).

    ``paper-scaling-5`` is ``("paper-scaling", {"n_agents": 5})``.
    """
    if name in REGISTRY:
        return name, {}
    if name.startswith("paper-scaling-") and name.rsplit("-", 1)[1].isdigit():
        return "paper-scaling", {"n_agents": int(name.rsplit("-", 1)[1])}
    return None


def is_named(name: str) -> bool:
    """Whether ``name`` is a registered scenario name (not a file)."""
    return parse_name(name) is not None


def make(name: str | Path, **kwargs) -> Scenario:
    """The scenario of a name (with its keyword arguments) or a ``.json``/``.yaml`` file."""
    parsed = parse_name(str(name))
    if parsed is not None:
        key, fixed = parsed
        clash = sorted(set(fixed) & set(kwargs))
        if clash:
            raise ValidationError(clash[0], f"{name!r} already fixes {clash[0]}")
        accepted = set(inspect.signature(REGISTRY[key]).parameters)
        unknown = sorted(set(kwargs) - accepted)
        if unknown:
            takes = (
                f"takes only {', '.join(sorted(accepted))}"
                if accepted
                else "fixes its own agents and takes no arguments"
            )
            family = " (paper-scaling is its N-agent family)" if key == "paper-nominal" else ""
            raise ValidationError(unknown[0], f"scenario {key!r} {takes}, got {unknown[0]}{family}")
        return REGISTRY[key](**fixed, **kwargs)
    if is_scenario_file(name):
        if kwargs:
            raise ValidationError(sorted(kwargs)[0], f"a scenario file fixes its own problem, got {sorted(kwargs)}")
        return FixedScenario(load(name))
    raise ValidationError(
        "scenario", f"unknown scenario {str(name)!r} (known: {', '.join(REGISTRY)}, or a .json/.yaml file)"
    )


def get(name: str | Path, **kwargs) -> Problem:
    """A scenario's problem by name: ``paper-nominal``; ``paper-montecarlo`` (``seed``, ``n_agents``);
    ``paper-scaling`` (``n_agents``), also written ``paper-scaling-5``; ``compact`` (``n_agents``);
    or a scenario file path.
    """
    return make(name, **kwargs).make_world()
