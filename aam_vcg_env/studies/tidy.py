"""The tidy table of a study.

:func:`tidy_table` makes one row per (scenario, variant, report profile, agent) from the study's
tasks and the stored results, carrying everything needed to re-run the row alone
(:meth:`Task.from_row`). The columns, in order (:data:`TIDY_COLUMNS`):

==========================  =====================================================================
``study``                   ``sweep``, ``montecarlo`` or ``probe``
``run``                     Monte Carlo run / probe scenario index (0 for a sweep)
``scenario``                scenario name (``paper-montecarlo``, ``compact-2``, a file's name)
``scenario_spec``           JSON of the scenario spec (name and arguments, or the whole problem)
``seed``                    the scenario seed (``paper-montecarlo``), else missing
``n_agents``                number of agents
``variant``                 ``P1`` .. ``P5``
``options``                 JSON of the mechanism options that differ from the defaults
``profile``                 report profile label (``truthful``, ``misreport``, ``lambda=0.1``, ...)
``multipliers``             JSON of the whole report profile (one multiplier per agent)
``deviator``                the agent whose report the study varies (missing: nobody)
``task_key``                the task's key in ``store.sqlite``
``agent``                   0-based agent index (the paper numbers from 1: its agent 1 is our 0)
``is_deviator``             ``agent == deviator``
``multiplier``              the agent's ``lambda_Q`` (its report is ``lambda * theta``)
``multiplier_R``            the agent's ``lambda_R`` (equal to ``multiplier`` for scalar reports)
``true_cost``               ``J_i`` of the executed trajectory under the true weights
``reported_cost``           ``J_i(y*)`` under the reported weights
``pivot_cost``              Clarke pivot (NaN where the variant has no transfer)
``transfer``                ``t_i`` (a charge when positive)
``utility``                 ``u_i = -J_i - t_i``
``social_valuation``        ``V = -sum_i J_i`` of the run
``status``                  the run's status (``ok``, ``stage1_failed``, ..., or ``error``)
``safe``                    the executed trajectories passed the safety check
``min_separation``          smallest pairwise distance (m)
``min_obstacle_clearance``  smallest distance to a wall (m)
``central_calls``           the paper's central call count
==========================  =====================================================================

The files a study writes: :mod:`aam_vcg_env.studies.outputs`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import pandas as pd

from aam_vcg_env.studies.tasks import AGENT_FIELDS, Task, canonical_json

TIDY_COLUMNS = (
    "study", "run", "scenario", "scenario_spec", "seed", "n_agents", "variant", "options", "profile",
    "multipliers", "deviator", "task_key", "agent", "is_deviator", "multiplier", "multiplier_R",
    "true_cost", "reported_cost", "pivot_cost", "transfer", "utility", "social_valuation", "status", "safe",
    "min_separation", "min_obstacle_clearance", "central_calls",
)  # fmt: skip

#: a task of a study with its labels (``run``, ``profile``, ``deviator``)
Entry = tuple[Task, Mapping[str, Any]]


def tidy_table(study: str, entries: Iterable[Entry], results: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """One row per (task, agent) of ``entries`` (first entry per key wins) with :data:`TIDY_COLUMNS`."""
    rows: list[dict[str, Any]] = []
    seen: set[tuple] = set()
    for task, labels in entries:
        ident = (task.key, labels.get("run", 0), labels.get("profile"))
        if ident in seen:
            continue
        seen.add(ident)
        result = results[task.key]
        lam = task.multipliers_array()
        deviator = labels.get("deviator")
        common = {
            "study": study,
            "run": int(labels.get("run", 0)),
            "scenario": task.scenario_name,
            "scenario_spec": canonical_json(task.scenario),
            "seed": task.seed,
            "n_agents": lam.shape[0],
            "variant": task.variant,
            "options": canonical_json(task.options),
            "profile": str(labels["profile"]),
            "multipliers": canonical_json(task.to_dict()["multipliers"]),
            "deviator": deviator,
            "task_key": task.key,
        }
        for i in range(lam.shape[0]):
            row = dict(common)
            row.update(agent=i, is_deviator=deviator is not None and i == deviator)
            row.update(multiplier=float(lam[i, 0]), multiplier_R=float(lam[i, 1]))
            for name in AGENT_FIELDS:
                row[name] = _float(result[name][i])
            row.update(
                social_valuation=_float(result["social_valuation"]),
                status=str(result["status"]),
                safe=bool(result["safe"]),
                min_separation=_float(result["min_separation"]),
                min_obstacle_clearance=_float(result["min_obstacle_clearance"]),
                central_calls=int(result["central_calls"]),
            )
            rows.append(row)
    frame = pd.DataFrame(rows, columns=list(TIDY_COLUMNS))
    for name in ("seed", "deviator", "run"):
        frame[name] = frame[name].astype("Int64")
    for name in ("n_agents", "agent", "central_calls"):
        frame[name] = frame[name].astype("int64")
    for name in ("is_deviator", "safe"):
        frame[name] = frame[name].astype(bool)
    return frame


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)
