"""Reward functions injected into the environment.

Each maps an outcome to one reward per agent. A failed outcome (no allocation, a failed
execution, or unsafe trajectories) counts as the utility ``failure_utility * s_i`` for every
agent, so training never sees NaN.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

import planners
from planners.cost import trajectory_cost
from planners.initial_guess import initial_guess

#: statuses whose utilities are used as they are (pivot_failed keeps a safe allocation)
USABLE_STATUSES = (planners.Status.OK, planners.Status.PIVOT_FAILED)


def utility_scale(problem: planners.Problem) -> np.ndarray:
    """``s_i``: agent ``i``'s true cost along the documented Stage-1 initial guess.

    Solver-free and deterministic, it is of the order of the agent's cost in any allocation,
    so ``u_i / s_i`` is of order one across scenarios and cost scales.
    """
    states, controls = initial_guess(problem)
    return np.array(
        [
            max(trajectory_cost(states[i], controls[i], a.goal, a.Q, a.Qf, a.R), 1.0)
            for i, a in enumerate(problem.agents)
        ]
    )


def effective_utility(outcome: planners.Outcome, scale: np.ndarray, failure_utility: float) -> np.ndarray:
    """The outcome's utilities, or ``failure_utility * s_i`` when it failed."""
    if outcome.status in USABLE_STATUSES and np.all(np.isfinite(outcome.utility)):
        return np.asarray(outcome.utility, dtype=float)
    return failure_utility * scale


class RewardFunction(Protocol):
    def __call__(
        self,
        outcome: planners.Outcome,
        scale: np.ndarray,
        truthful_outcome: Callable[[int], planners.Outcome],
    ) -> np.ndarray: ...


class UtilityReward:
    """``r_i = u_i = -J_i - t_i``."""

    def __init__(self, failure_utility: float = -10.0) -> None:
        self.failure_utility = failure_utility

    def __call__(self, outcome, scale, truthful_outcome) -> np.ndarray:
        return effective_utility(outcome, scale, self.failure_utility)


class ScaledUtilityReward(UtilityReward):
    """``r_i = u_i / s_i`` (see :func:`utility_scale`)."""

    def __call__(self, outcome, scale, truthful_outcome) -> np.ndarray:
        return effective_utility(outcome, scale, self.failure_utility) / scale


class TruthfulGainReward(UtilityReward):
    """``r_i = u_i - u_i(truthful)``: the gain of agent ``i``'s report over reporting its true
    type, the others' reports held fixed (one extra mechanism run per agent, cached)."""

    def __call__(self, outcome, scale, truthful_outcome) -> np.ndarray:
        utility = effective_utility(outcome, scale, self.failure_utility)
        gains = np.zeros_like(utility)
        for i in range(len(utility)):
            if np.all(outcome.multipliers[i] == 1.0):
                continue  # already truthful: the gain is zero by definition
            truth = effective_utility(truthful_outcome(i), scale, self.failure_utility)
            gains[i] = utility[i] - truth[i]
        return gains


def make_reward(mode: str, failure_utility: float) -> RewardFunction:
    return {"utility": UtilityReward, "scaled": ScaledUtilityReward, "gain": TruthfulGainReward}[mode](failure_utility)
