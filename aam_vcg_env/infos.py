"""The info schema: the same numeric keys at ``reset`` and at every ``step``, for every agent.

Every value is a number (``float``, ``int`` or ``bool``) or, for a per-term report's ``multiplier``,
a float array of shape ``(2,)``, so the infos stack into tensors (TorchRL's ``PettingZooWrapper``
builds one spec per key from the infos of ``reset``). An info never holds NaN: PettingZoo's seed
test and Gymnasium's determinism checks compare infos with ``==``, and ``NaN != NaN``. Where there
is no number, before the first step of an episode or where the run produced none (a failed run's
costs, P1's pivot), the value is :data:`MISSING` (0.0, the value TorchRL gives data that is not
there) and ``status_code`` says why: :data:`NOT_RUN` before the first step, a failure's code after
it. ``env.last_outcome`` keeps the run's own numbers, NaN included.

The strings of a run (scenario name, status name, failure message) are not in the infos:
:meth:`aam_vcg_env.LandingParallelEnv.run_info` returns them, and ``env.last_outcome`` is the
whole outcome. :func:`status_name` turns a ``status_code`` back into its name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import planners

#: ``status_code`` before the first step of an episode (no mechanism run yet)
NOT_RUN = -1
#: the value of a float field that has no number (before the first step; NaN in the outcome)
MISSING = 0.0
#: the name :func:`status_name` gives :data:`NOT_RUN`
NOT_RUN_NAME = "not_run"


@dataclass(frozen=True)
class InfoField:
    """One key of the per-agent info dict: its type, its meaning and its value before the first step."""

    key: str
    type: str
    meaning: str
    before: str


#: every key of an agent's info dict, in order (``mechanism_seconds`` only with ``include_timings=True``;
#: ``learner`` only in :class:`aam_vcg_env.SingleReportEnv`)
INFO_SCHEMA: tuple[InfoField, ...] = (
    InfoField(
        "multiplier",
        "float, or float array (2,) with report='per_term'",
        "the report multiplier `lambda_i` the mechanism received (`(lambda_Q, lambda_R)` per term; always > 0)",
        "0.0",
    ),
    InfoField("true_cost", "float", "`J_i` of the executed trajectory under the agent's true type", "0.0"),
    InfoField("reported_cost", "float", "`J_i` of the allocation under the reported type", "0.0"),
    InfoField("pivot_cost", "float", "the Clarke pivot: the others' reported cost without `i` (0.0 under P1)", "0.0"),
    InfoField("transfer", "float", "the payment `t_i` (0 under P1)", "0.0"),
    InfoField("utility", "float", "the quasilinear utility `u_i = -J_i(true) - t_i`", "0.0"),
    InfoField("reward", "float", "the step's reward (`reward_mode`; a failed run's is the failure utility)", "0.0"),
    InfoField("status_code", "int", "the run's status, a key of `planners.STATUS_CODES`", "-1 (`NOT_RUN`)"),
    InfoField("safe", "bool", "the executed trajectories passed the safety check", "False"),
    InfoField("min_separation", "float", "smallest distance between two aircraft at the samples, m", "0.0"),
    InfoField("central_calls", "int", "central solves of the run (Stage 1 and leave-one-out pipelines)", "0"),
    InfoField("round", "int", "rounds played in this episode (the step's round, from 1)", "0"),
    InfoField("cumulative_transfer", "float", "the agent's transfers summed over the episode's usable rounds", "0.0"),
    InfoField(
        "mechanism_seconds",
        "float",
        "wall time of the mechanism run, s (a cached run repeats it); only with `include_timings=True`",
        "0.0",
    ),
    InfoField("learner", "int", "the learning agent's index; only in `SingleReportEnv`", "the drawn learner"),
)

#: the keys of the parallel env's infos without ``include_timings`` (the schema's first 13)
BASE_KEYS: tuple[str, ...] = tuple(f.key for f in INFO_SCHEMA if f.key not in ("mechanism_seconds", "learner"))


def status_name(code: int) -> str:
    """The status name of ``code`` (``"not_run"`` for :data:`NOT_RUN`); a ``ValueError`` for an unknown code."""
    if code == NOT_RUN:
        return NOT_RUN_NAME
    try:
        return planners.STATUS_CODES[int(code)].value
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"unknown status code {code!r} (known: {NOT_RUN}, {sorted(planners.STATUS_CODES)})") from None


def number(value: float) -> float:
    """``value`` as a float, :data:`MISSING` where it is NaN (infinities stay: they compare equal)."""
    value = float(value)
    return MISSING if value != value else value


def missing_multiplier(n_terms: int) -> float | np.ndarray:
    """The ``multiplier`` before the first step: :data:`MISSING`, in both terms for a per-term report."""
    return MISSING if n_terms == 1 else np.full(2, MISSING)


@dataclass(frozen=True)
class RunInfo:
    """The strings of the last mechanism run, next to its status code (:meth:`LandingParallelEnv.run_info`).

    Before the first step of an episode ``scenario`` is the current scenario's name, ``status`` is
    ``"not_run"``, ``status_code`` is :data:`NOT_RUN` and ``message`` is empty.
    """

    scenario: str
    variant: str
    round: int
    status: str
    status_code: int
    message: str
