"""Plain result records passed between the stages of the mechanism."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SolveRecord:
    """What one solver call reported: ``success``, the solver's own ``return_status``."""

    stage: str
    success: bool
    return_status: str
    iterations: int
    seconds: float

    def to_dict(self) -> dict:
        return {
            "stage": self.stage,
            "success": self.success,
            "return_status": self.return_status,
            "iterations": self.iterations,
            "seconds": self.seconds,
        }


@dataclass(frozen=True, eq=False)
class TrajectorySet:
    """States ``(N, T+1, 4)`` and controls ``(N, T, 2)`` of a group of agents."""

    states: np.ndarray
    controls: np.ndarray

    @property
    def positions(self) -> np.ndarray:
        return self.states[..., :2]

    def without(self, i: int) -> TrajectorySet:
        keep = [j for j in range(self.states.shape[0]) if j != i]
        return TrajectorySet(self.states[keep], self.controls[keep])


@dataclass(frozen=True, eq=False)
class Stage1Result:
    """Nominal trajectories of the central NLP and its solver record."""

    trajectories: TrajectorySet
    objective: float
    record: SolveRecord


@dataclass(frozen=True, eq=False)
class AgentPlan:
    """One agent's corridor-QP solution: trajectory, mixing variables ``mu_{i.,k}`` and cost."""

    states: np.ndarray
    controls: np.ndarray
    mixing: np.ndarray  # (N-1, T+1), the shares this agent claims against each other agent
    cost: float
    record: SolveRecord
