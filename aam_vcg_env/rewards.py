"""Reward functions injected into the environment.

Each maps an outcome to one reward per agent. A failed outcome (no allocation, a failed
execution, or unsafe trajectories) counts as the utility ``failure_utility * s_i`` for every
agent, so training never sees NaN. So does ``pivot_failed`` (a leave-one-out run failed after
every candidate passing order, so that agent's transfer is the zero fallback and its game would
silently be P1's), unless ``pivot_failure="fallback"`` keeps the fallback utilities as before.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

import planners
from planners.cost import trajectory_cost
from planners.stage1.initial_guess import initial_guess

#: statuses whose utilities are used as they are, per ``pivot_failure`` mode
USABLE_BY_PIVOT_FAILURE = {
    "failure": (planners.Status.OK,),
    "fallback": (planners.Status.OK, planners.Status.PIVOT_FAILED),  # the fallback pivot's utilities
}
PIVOT_FAILURE_MODES = tuple(USABLE_BY_PIVOT_FAILURE)
#: the statuses a safe allocation has (pivot_failed keeps one)
USABLE_STATUSES = USABLE_BY_PIVOT_FAILURE["fallback"]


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


def effective_utility(
    outcome: planners.Outcome, scale: np.ndarray, failure_utility: float, pivot_failure: str = "failure"
) -> np.ndarray:
    """The outcome's utilities, or ``failure_utility * s_i`` when it failed (``pivot_failed``
    counts as failed unless ``pivot_failure == "fallback"``)."""
    if outcome.status in USABLE_BY_PIVOT_FAILURE[pivot_failure] and np.all(np.isfinite(outcome.utility)):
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

    def __init__(self, failure_utility: float = -10.0, pivot_failure: str = "failure") -> None:
        self.failure_utility = failure_utility
        self.pivot_failure = pivot_failure

    def utility(self, outcome: planners.Outcome, scale: np.ndarray) -> np.ndarray:
        return effective_utility(outcome, scale, self.failure_utility, self.pivot_failure)

    def __call__(self, outcome, scale, truthful_outcome) -> np.ndarray:
        return self.utility(outcome, scale)


class ScaledUtilityReward(UtilityReward):
    """``r_i = u_i / s_i`` (see :func:`utility_scale`)."""

    def __call__(self, outcome, scale, truthful_outcome) -> np.ndarray:
        return self.utility(outcome, scale) / scale


class TruthfulGainReward(UtilityReward):
    """``r_i = u_i - u_i(truthful)``: the gain of agent ``i``'s report over reporting its true
    type, the others' reports held fixed (one extra mechanism run per agent, cached)."""

    def __call__(self, outcome, scale, truthful_outcome) -> np.ndarray:
        utility = self.utility(outcome, scale)
        gains = np.zeros_like(utility)
        for i in range(len(utility)):
            if np.all(outcome.multipliers[i] == 1.0):
                continue  # already truthful: the gain is zero by definition
            truth = self.utility(truthful_outcome(i), scale)
            gains[i] = utility[i] - truth[i]
        return gains


def make_reward(mode: str, failure_utility: float, pivot_failure: str = "failure") -> RewardFunction:
    classes = {"utility": UtilityReward, "scaled": ScaledUtilityReward, "gain": TruthfulGainReward}
    return classes[mode](failure_utility, pivot_failure)
