"""Outcome statuses: every way a mechanism run can end, as one enum."""

from __future__ import annotations

from collections.abc import Mapping
from enum import Enum
from types import MappingProxyType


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


#: every status's number, as the environment's ``status_code`` carries it (fixed: a new status gets a
#: new number, an old number never changes meaning)
STATUS_CODES: Mapping[int, Status] = MappingProxyType(
    {
        0: Status.OK,
        1: Status.STAGE1_FAILED,
        2: Status.CORRIDOR_FAILED,
        3: Status.FINAL_INFEASIBLE,
        4: Status.EXECUTION_FAILED,
        5: Status.PIVOT_FAILED,
        6: Status.UNSAFE,
    }
)


def status_code(status: Status | str) -> int:
    """The number of ``status`` in :data:`STATUS_CODES` (a ``ValueError`` for an unknown status)."""
    status = Status(status)
    return next(code for code, s in STATUS_CODES.items() if s is status)
