"""Mechanism options, validated up front."""

from __future__ import annotations

from dataclasses import dataclass

from planners.corridor_qp import QP_BACKENDS
from planners.errors import ValidationError, finite_number

VARIANTS = ("P1", "P2", "P3", "P4", "P5")
PIVOT_MODES = ("pipeline", "best")
LOO_GUESSES = ("cold", "allocation")
STAGE1_SOLVERS = ("ipopt", "scp")


@dataclass(frozen=True)
class MechanismOptions:
    """Options of :func:`planners.run`.

    Attributes:
        bounded_mixing: bound ``mu_ij`` to ``[r_c/d, 1 - r_c/d]`` (our feasibility fix) instead
            of the paper's ``[0, 1]``.
        pivot: ``"pipeline"`` (the paper's: the leave-one-out pipeline's reported cost) or
            ``"best"`` (the lower of that and the others' reported cost in ``y*``; ``t_i >= 0``).
        loo_guess: initial guess of leave-one-out Stage 1: ``"cold"`` (the documented guess of
            the reduced problem; the pivot then depends on the others' reports only, as VCG
            needs) or ``"allocation"`` (``y*`` without agent ``i``: faster, fewer bad local optima,
            but the pivot may then depend on agent ``i``'s own report).
        qp_backend: ``"piqp"`` (default) or ``"ipopt"`` for every corridor QP.
        tie_break: weight of the Stage-2 / P5 tie-break relative to the scaled cost.
        stage1_solver: ``"scp"`` (default: sequential convex QPs with tangent halfspaces,
            :mod:`planners.stage1_scp`; falls back to IPOPT from the same guess if a QP fails or
            it does not settle) or ``"ipopt"`` (the NLP directly). On the nominal case and the
            Monte Carlo seeds measured, SCP ended at equal or lower objectives and made the whole
            P4 mechanism about 2.5x faster (its leave-one-out problems especially).
        workers: processes for the leave-one-out pipelines (1: in this process). Each worker
            builds its own solvers once and keeps them; the numbers are identical.
    """

    bounded_mixing: bool = True
    pivot: str = "pipeline"
    loo_guess: str = "cold"
    qp_backend: str = "piqp"
    tie_break: float = 1e-6
    stage1_solver: str = "scp"
    workers: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.bounded_mixing, bool):
            raise ValidationError("bounded_mixing", f"must be True or False, got {self.bounded_mixing!r}")
        if self.pivot not in PIVOT_MODES:
            raise ValidationError("pivot", f"expected one of {PIVOT_MODES}, got {self.pivot!r}")
        if self.loo_guess not in LOO_GUESSES:
            raise ValidationError("loo_guess", f"expected one of {LOO_GUESSES}, got {self.loo_guess!r}")
        if self.qp_backend not in QP_BACKENDS:
            raise ValidationError("qp_backend", f"expected one of {QP_BACKENDS}, got {self.qp_backend!r}")
        if self.stage1_solver not in STAGE1_SOLVERS:
            raise ValidationError("stage1_solver", f"expected one of {STAGE1_SOLVERS}, got {self.stage1_solver!r}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise ValidationError("workers", f"must be an integer >= 1, got {self.workers!r}")
        object.__setattr__(self, "tie_break", finite_number(self.tie_break, "tie_break", minimum=0.0))
