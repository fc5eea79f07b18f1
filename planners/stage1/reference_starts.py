"""Report-independent warm starts for the leave-one-out runs (``loo_guess="reference"``).

Leave-one-out run ``-i`` from candidate order ``k`` starts Stage 1 at the Stage-1 solution of the
*reduced* problem (agent ``i`` removed) with every agent's public reference type
(:func:`planners.problem.reference_type`) from order ``k``'s documented start, instead of at that
start itself. The start depends on the scenario, the order and the Stage-1 options alone, never on
a report, so agent ``i``'s pivot still ignores ``i``'s report exactly as with ``"cold"``; it is
solved once per scenario and kept in the :class:`planners.MechanismCache`. Where the reference solve
fails, the run starts from the order's documented guess (the ``"cold"`` start).

Why: the reduced problem with the others' reports is usually close to its reference version, so
SCP starts near its fixed point (on ``paper-scaling`` N = 5, 7-17 SCP iterations per
leave-one-out Stage 1 instead of 17-33, at a lower objective in every run measured;
docs/performance.md). The reference solves cost one Stage 1 per agent on the first run of a
scenario, so it pays when a scenario is run more than once (an environment episode, a sweep, a
best-response search), not in a study that runs each scenario once or twice.
"""

from __future__ import annotations

from planners.cache import MechanismCache
from planners.options import MechanismOptions
from planners.problem import Problem, reference_type
from planners.results import TrajectorySet
from planners.serialization import scenario_digest
from planners.stage1.initial_guess import initial_guess
from planners.stage1.passing_orders import Order
from planners.stage1.solve import solve_stage1


def start_key(problem: Problem, order: Order | None, options: MechanismOptions) -> str:
    """What a reference start depends on: the scenario's data (not its name), the order and the Stage-1 options."""
    order_list = None if order is None else list(order)
    return scenario_digest(problem, reference_start={"order": order_list, **options.stage1_settings()})


def reference_start(
    problem: Problem, order: Order | None, options: MechanismOptions, cache: MechanismCache
) -> TrajectorySet:
    """Stage 1 of ``problem`` with the public reference types from ``order``'s start (the start
    itself when that solve fails), built on the first call and then taken from ``cache``."""

    def build() -> TrajectorySet:
        guess = TrajectorySet(*initial_guess(problem, order))
        weights = [reference_type(a) for a in problem.agents]
        stage1 = solve_stage1(problem, weights, options, cache, guess)
        return stage1.trajectories if stage1.record.success else guess

    return cache.reference_start(start_key(problem, order, options), build)
