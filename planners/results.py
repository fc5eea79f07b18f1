"""Plain result records passed between the stages of the mechanism: solver records, trajectory
sets, Stage-1 and agent-QP results, the allocation and the transfers (the modules that compute
them import them from here)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from planners.status import Status

if TYPE_CHECKING:
    from planners.geometry.halfspaces import Halfspaces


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


@dataclass(frozen=True, eq=False)
class Allocation:
    """The planner's allocation ``y*`` for one report profile, with what produced it."""

    status: Status
    message: str
    trajectories: TrajectorySet | None
    reported_cost: np.ndarray  # (N,), J_i(y*, theta~_i)
    nominal: TrajectorySet | None = None
    halfspaces: Halfspaces | None = None
    mixing: np.ndarray | None = None  # (N, N, T+1), mu*
    central_calls: int = 0
    records: tuple[SolveRecord, ...] = ()
    timings: dict = field(default_factory=dict)
    stage1_order: tuple[int, ...] | None = None  # the winning candidate's passing order (None: documented guess)
    candidates: int = 1  # how many candidate starts were run
    pruned: int = 0  # P6: candidate joint QPs not solved because their lower bound could not win

    @property
    def ok(self) -> bool:
        return self.status is Status.OK


@dataclass(frozen=True, eq=False)
class Transfers:
    """Pivot costs, transfers and how each pivot was obtained."""

    pivot_cost: np.ndarray  # (N,)
    transfer: np.ndarray  # (N,)
    pivot_source: tuple[str, ...]
    central_calls: int
    status: Status
    messages: tuple[str, ...]
    records: tuple[SolveRecord, ...]
    seconds: float
    pipeline_seconds: tuple[float, ...] = ()  # each leave-one-out pipeline's wall time, where it ran
