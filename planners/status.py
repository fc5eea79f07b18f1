"""Outcome statuses: every way a mechanism run can end, as one enum."""

from __future__ import annotations

from enum import Enum


class Status(str, Enum):
    """The status of a mechanism run (its value is what the outcome JSON stores).

    - ``ok``: every solve succeeded and the executed trajectories passed the safety check.
    - ``stage1_failed``: the central NLP did not converge, or its nominal trajectories are not
      separated enough to build corridors. No allocation.
    - ``corridor_failed``: a Stage-2 corridor QP (or P5's joint QP) failed. No allocation.
    - ``final_infeasible``: a final re-solve in the reconciled corridors failed (the paper's
      unbounded mixing form can cause this). No allocation.
    - ``execution_failed``: an agent's execution QP with its true type failed.
    - ``pivot_failed``: a leave-one-out pipeline failed; that agent's pivot falls back to the
      others' reported cost in ``y*`` (zero transfer). The allocation itself is fine.
    - ``unsafe``: the executed trajectories failed the independent safety check.
    """

    OK = "ok"
    STAGE1_FAILED = "stage1_failed"
    CORRIDOR_FAILED = "corridor_failed"
    FINAL_INFEASIBLE = "final_infeasible"
    EXECUTION_FAILED = "execution_failed"
    PIVOT_FAILED = "pivot_failed"
    UNSAFE = "unsafe"

    def __str__(self) -> str:
        return self.value
