"""Mechanism options, validated up front: the one typed definition that :func:`planners.run`, the
studies, the environment config and the command line (its mechanism flags) all read.

A choice is a ``Literal`` type (its values: :func:`choices`); a new option is one field here.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields, replace
from functools import cache
from typing import Any, Literal, get_args, get_type_hints

import numpy as np

from planners.errors import ValidationError, finite_number
from planners.solvers.settings import CORRIDOR_SCREEN_MARGIN, JOINT_SCREEN_MARGIN, NLP_MAX_ITER, QP_MAX_ITER, QpBackend
from planners.variants import VARIANT_SPECS

PivotMode = Literal["pipeline", "best"]
LooGuess = Literal["cold", "allocation", "reference"]
Stage1Solver = Literal["ipopt", "scp", "lifted"]
Pipelines = Literal["processes", "ray"]

PIVOT_MODES: tuple[str, ...] = get_args(PivotMode)
LOO_GUESSES: tuple[str, ...] = get_args(LooGuess)
QP_BACKENDS: tuple[str, ...] = get_args(QpBackend)
STAGE1_SOLVERS: tuple[str, ...] = get_args(Stage1Solver)
PIPELINES: tuple[str, ...] = get_args(Pipelines)


def check_orders_setting(setting) -> None:
    """Validate ``stage1_orders``: ``"guess"``, ``"all"`` or an integer ``K >= 1``
    (:mod:`planners.stage1.passing_orders`)."""
    if setting in ("guess", "all"):
        return
    if isinstance(setting, bool) or not isinstance(setting, int) or setting < 1:
        raise ValidationError("stage1_orders", f'expected "guess", "all" or an integer >= 1, got {setting!r}')


def check_variant(variant: Any, field: str = "variant") -> str:
    """``variant`` if it is a row of :data:`planners.variants.VARIANT_SPECS`; a :class:`ValidationError`
    naming ``field`` otherwise."""
    if not isinstance(variant, str) or variant not in VARIANT_SPECS:
        raise ValidationError(field, f"expected one of {tuple(VARIANT_SPECS)}, got {variant!r}")
    return variant


def check_variants(variants: Iterable[Any], field: str = "variants") -> list[str]:
    """A non-empty list of variants without repeats (order kept), each checked by :func:`check_variant`."""
    values = list(dict.fromkeys(variants))
    if not values:
        raise ValidationError(field, "empty list")
    return [check_variant(v, field) for v in values]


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
            but the pivot may then depend on agent ``i``'s own report) or ``"reference"`` (the
            reduced problem's Stage 1 with the public reference types, solved once per scenario,
            :mod:`planners.stage1.reference_starts`: report-independent like ``"cold"``, fewer SCP
            iterations once a scenario has been run; its pivots can end in other local optima
            than the cold ones, lower ones where measured).
        qp_backend: ``"piqp"`` (default) or ``"ipopt"`` for every corridor QP.
        tie_break: weight of the Stage-2 / P5 tie-break relative to the scaled cost.
        stage1_solver: ``"lifted"`` (default: the SCP's coarse phase, then IPOPT on the lifted NLP
            over the trajectories and one separating direction per item, to its KKT point,
            :mod:`planners.stage1.fine`; the plain SCP when that fails), ``"scp"`` (sequential
            convex QPs with tangent halfspaces to their end, :mod:`planners.stage1.scp`, which can
            stop above the lifted NLP's KKT point where an edge contact's forces are unbalanced)
            or ``"ipopt"`` (the NLP directly). ``"scp"`` and ``"lifted"`` fall back to IPOPT from
            the same guess if their QPs fail; measurements in docs/performance.md.
        workers: processes for the leave-one-out pipelines (1: in this process). Each worker
            builds its own solvers once and keeps them; the numbers are identical. The workers are
            spawned (a script that asks for them needs the usual ``if __name__ == "__main__":``
            guard) and shut down at exit or by :func:`planners.mechanism.pools.shutdown_pools`.
        pipelines: where the leave-one-out pipelines run: ``"processes"`` (default: in this
            process, or a local pool of ``workers`` processes) or ``"ray"`` (one Ray task per
            pipeline, on the cluster ``ray.init()`` reaches: the one ``RAY_ADDRESS`` names, else a
            local Ray instance started for it, of ``workers`` CPUs or, with ``workers=1``, every
            core). Each Ray worker keeps its built
            solvers; the numbers are identical to ``workers=1``. Needs ``pip install "aam-vcg-env[ray]"``.
        inter_sample_safety: enforce safety *between* the samples too (default ``True``;
            docs/reliability.md). Stage 1 keeps the nominal continuous-time curves ``2r + delta``
            apart (and ``r + delta`` from the obstacles) with one separating direction per
            interval, and every corridor QP (Stage 2, P5's joint QP, the final re-solve and the
            execution) keeps the three Bezier control points of each interval inside a halfspace
            split of that interval, so the executed trajectories are separated in continuous time,
            not only at the samples. ``False`` is the paper's sampled-only semantics (separation
            and clearance at the samples, as the paper states the safety constraints), kept
            for reproducing the paper: its plans can dip below ``2r`` and ``r`` between samples
            (0.594 m and 0.279 m on ``paper-nominal``). The default was ``False`` in the package's
            first versions (``CHANGELOG.md``); ``docs/design.md#safety-between-the-samples`` says why
            it is ``True`` (the check covers the whole executed path, the sampled-only one is an option).
        continuous_safety: whether the continuous-time margins are part of the safety verdict
            (``safe``, status ``unsafe``); ``None`` (default) follows ``inter_sample_safety``, so by
            default an ``ok`` outcome is certified over the whole executed path. The margins are
            always measured and reported (``min_separation_continuous``).
        stage1_max_iter: IPOPT's iteration limit in Stage 1 (the NLP, and the fallback of SCP).
            Hitting it is the status ``stage1_failed`` (``Maximum_Iterations_Exceeded``).
        qp_max_iter: iteration limit of every corridor / joint QP (PIQP, and IPOPT's fallback).
        corridor_screen_margin: the agent-level corridor QPs (Stage 2, the final re-solve, the
            execution) start with the rows of the items (other agent or obstacle, step) whose least
            slack at the guess is at most this (m), and add the rows their solution violates until
            every row holds (:mod:`planners.corridors.screened_qp`): the same QP's solution with
            fewer rows. ``inf``: every row from the start (the symbolic QP); IPOPT's QPs carry every row.
        joint_screen_margin: the same for P5/P6's joint QP (:mod:`planners.corridors.screened_joint_qp`):
            its items are (pair, step) with both agents' rows, and (agent, obstacle, step); an item left
            out has its ``mu`` at the even split. ``inf``: the symbolic QP with every row.
        stage1_orders: the candidate passing orders Stage 1 starts from
            (:mod:`planners.stage1.passing_orders`): ``"guess"`` (the single documented start), an integer
            ``K`` (the landing order, then the ``K - 1`` orders nearest to it) or ``"all"``. The
            pipeline runs from each and the lowest reported social cost wins; leave-one-out runs
            use the induced orders. For P6 it is the set of reference candidates. ``None``
            (default): ``6`` for P6, ``"guess"`` for P1-P5 (:data:`planners.variants.VARIANT_SPECS`).
    """

    bounded_mixing: bool = True
    pivot: PivotMode = "pipeline"
    loo_guess: LooGuess = "cold"
    qp_backend: QpBackend = "piqp"
    tie_break: float = 1e-6
    stage1_solver: Stage1Solver = "lifted"
    workers: int = 1
    pipelines: Pipelines = "processes"
    inter_sample_safety: bool = True
    continuous_safety: bool | None = None
    stage1_max_iter: int = NLP_MAX_ITER
    qp_max_iter: int = QP_MAX_ITER
    corridor_screen_margin: float = CORRIDOR_SCREEN_MARGIN
    joint_screen_margin: float = JOINT_SCREEN_MARGIN
    stage1_orders: str | int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.bounded_mixing, bool):
            raise ValidationError("bounded_mixing", f"must be True or False, got {self.bounded_mixing!r}")
        for name, allowed in choices().items():
            if getattr(self, name) not in allowed:
                raise ValidationError(name, f"expected one of {allowed}, got {getattr(self, name)!r}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise ValidationError("workers", f"must be an integer >= 1, got {self.workers!r}")
        object.__setattr__(self, "tie_break", finite_number(self.tie_break, "tie_break", minimum=0.0))
        if not isinstance(self.inter_sample_safety, bool):
            raise ValidationError("inter_sample_safety", f"must be True or False, got {self.inter_sample_safety!r}")
        if self.continuous_safety is None:
            object.__setattr__(self, "continuous_safety", self.inter_sample_safety)
        elif not isinstance(self.continuous_safety, bool):
            raise ValidationError("continuous_safety", f"must be True, False or None, got {self.continuous_safety!r}")
        for name in ("stage1_max_iter", "qp_max_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValidationError(name, f"must be an integer >= 1, got {value!r}")
            object.__setattr__(self, name, int(value))
        for name in ("corridor_screen_margin", "joint_screen_margin"):
            margin = getattr(self, name)
            if isinstance(margin, bool) or not isinstance(margin, (int, float, np.floating)) or not margin >= 0:
                raise ValidationError(name, f"must be a number >= 0 (m) or inf, got {margin!r}")
            object.__setattr__(self, name, float(margin))
        if self.stage1_orders is not None:
            check_orders_setting(self.stage1_orders)

    def stage1_settings(self) -> dict[str, Any]:
        """The options a Stage-1 solve reads (part of the key of what is cached per scenario)."""
        return {
            "stage1_solver": self.stage1_solver,
            "stage1_max_iter": self.stage1_max_iter,
            "inter_sample_safety": self.inter_sample_safety,
        }

    def for_variant(self, variant: str) -> MechanismOptions:
        """These options with ``stage1_orders`` resolved: ``None`` is the variant's default
        (:attr:`planners.variants.VariantSpec.stage1_orders`)."""
        if self.stage1_orders is not None:
            return self
        return replace(self, stage1_orders=VARIANT_SPECS[variant].stage1_orders)

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any] | None) -> MechanismOptions:
        """The options of a mapping of field names; an unknown name is a :class:`ValidationError` naming it."""
        options = dict(options or {})
        known = sorted(f.name for f in fields(cls))
        unknown = sorted(set(options) - set(known))
        if unknown:
            raise ValidationError(unknown[0], f"unknown option (known: {known})")
        return cls(**options)


@cache
def choices() -> dict[str, tuple[str, ...]]:
    """``{field: allowed values}`` of every ``Literal`` field of :class:`MechanismOptions`, in field order."""
    hints = get_type_hints(MechanismOptions)
    return {f.name: get_args(hints[f.name]) for f in fields(MechanismOptions) if _is_literal(hints[f.name])}


def _is_literal(hint: Any) -> bool:
    return getattr(hint, "__origin__", None) is Literal
