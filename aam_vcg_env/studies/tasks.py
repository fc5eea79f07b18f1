"""Study tasks: one mechanism run, keyed by what determines its result.

A :class:`Task` is ``(scenario spec, variant, report profile, options, seed)``. Its
:attr:`Task.key` is the SHA-256 of the task's canonical JSON, so two tasks with the same inputs
have the same key whichever study built them (the truthful profile of a sweep and of a probe on
the same scenario are one task), and the key changes when any input changes:

- the **scenario spec** names a scenario (``{"name": "compact", "n_agents": 2}``, with the
  keyword arguments of :func:`planners.scenarios.get`), or embeds a whole problem
  (``{"problem": {...}}``, the outcome JSON's ``scenario`` block) for scenario files;
  ``paper-montecarlo`` draws its scenario from ``seed`` (the Monte Carlo protocol of
  :func:`planners.scenarios.montecarlo_case`);
- the **report profile** is one multiplier per agent (a number, or ``[lambda_Q, lambda_R]``);
- **options** are the :class:`planners.MechanismOptions` that differ from the defaults
  (``workers`` is dropped: it does not change the numbers).

:func:`execute_task` is the worker function every executor runs: it rebuilds the problem from
the spec, calls :func:`planners.run` and returns the outcome's numbers as a JSON-ready dict. It
never raises for a solver failure (that is the outcome's ``status``); an unexpected exception is
returned as ``status = "error"`` with its message, so one bad task does not stop a study.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import socket
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import planners
from planners import scenarios
from planners.options import check_variant
from planners.scenarios import montecarlo_case

#: the scenario name whose problem is drawn from the task's seed
MONTECARLO = "paper-montecarlo"
#: status of a task whose worker raised (not a mechanism status; retried on the next run)
ERROR_STATUS = "error"
#: per-agent numbers of a task result, in the order of the tidy tables
AGENT_FIELDS = ("true_cost", "reported_cost", "pivot_cost", "transfer", "utility")

_DEFAULT_OPTIONS = {f.name: f.default for f in dataclasses.fields(planners.MechanismOptions)}
_IGNORED_OPTIONS = ("workers",)


def canonical_json(value: Any) -> str:
    """Sorted keys, no whitespace, floats by ``repr`` (exact round trip): the text that is hashed."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


def normalize_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    """The mechanism options that differ from :class:`planners.MechanismOptions`' defaults.

    Validated by building the dataclass (a bad option raises :class:`planners.ValidationError`);
    ``{}`` and ``{"pivot": "pipeline"}`` normalize to the same ``{}``.
    """
    options = dict(options or {})
    checked = dataclasses.asdict(planners.MechanismOptions.from_mapping(options))
    return {
        k: v
        for k, v in sorted(checked.items())
        if k not in _IGNORED_OPTIONS and k in options and v != _DEFAULT_OPTIONS[k]
    }


def normalize_multipliers(multipliers: Sequence) -> list:
    """One entry per agent: a float (scalar report) or ``[lambda_Q, lambda_R]`` when they differ."""
    out: list = []
    for value in multipliers:
        if isinstance(value, (list, tuple, np.ndarray)):
            q, r = (float(v) for v in value)
            out.append(q if q == r else [q, r])
        else:
            out.append(float(value))
    return out


def normalize_scenario(spec: Mapping[str, Any]) -> dict[str, Any]:
    """A JSON-ready scenario spec (``name`` plus keyword arguments, or ``problem``)."""
    spec = dict(spec)
    if "problem" in spec:
        return {"name": str(spec.get("name", spec["problem"].get("name", "file"))), "problem": spec["problem"]}
    if "name" not in spec:
        raise planners.ValidationError("scenario", f"a scenario spec needs a name or a problem, got {spec}")
    return {k: (int(v) if isinstance(v, (np.integer,)) else v) for k, v in sorted(spec.items())}


def scenario_spec(name: str, n_agents: int | None = None) -> dict[str, Any]:
    """The spec of a scenario given as on the command line: a name (with ``n_agents``) or a file.

    A file is read once and embedded, so the task does not depend on the file staying there.
    """
    if scenarios.is_named(name):
        spec: dict[str, Any] = {"name": name}
        if n_agents is not None:
            spec["n_agents"] = int(n_agents)
        return spec
    # a file (or a ValidationError naming the scenario, or n_agents, which a file fixes)
    problem = scenarios.get(name, **({} if n_agents is None else {"n_agents": n_agents}))
    return {"name": problem.name, "problem": planners.problem_to_dict(problem)}


def build_problem(spec: Mapping[str, Any], seed: int | None = None) -> planners.Problem:
    """The :class:`planners.Problem` of a scenario spec (``paper-montecarlo`` drawn from ``seed``)."""
    if "problem" in spec:
        return planners.problem_from_dict(spec["problem"])
    kwargs = {k: v for k, v in spec.items() if k != "name"}
    if spec["name"] == MONTECARLO:
        if seed is None:
            raise planners.ValidationError("seed", "a paper-montecarlo task needs a seed")
        return montecarlo_case(int(seed), kwargs.get("n_agents", 3))[0]
    return scenarios.get(spec["name"], **kwargs)


@dataclass(frozen=True)
class Task:
    """One mechanism run. Build with :meth:`make` (normalizes every field)."""

    scenario: dict = field(hash=False)
    variant: str
    multipliers: tuple = field(hash=False)
    options: dict = field(default_factory=dict, hash=False)
    seed: int | None = None

    @classmethod
    def make(
        cls,
        scenario: Mapping[str, Any],
        variant: str,
        multipliers: Sequence,
        options: Mapping[str, Any] | None = None,
        seed: int | None = None,
    ) -> Task:
        check_variant(variant)
        lam = normalize_multipliers(multipliers)
        return cls(
            scenario=normalize_scenario(scenario),
            variant=str(variant),
            multipliers=tuple(tuple(v) if isinstance(v, list) else v for v in lam),
            options=normalize_options(options),
            seed=None if seed is None else int(seed),
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (also the payload sent to workers)."""
        return {
            "scenario": self.scenario,
            "variant": self.variant,
            "multipliers": [list(v) if isinstance(v, tuple) else v for v in self.multipliers],
            "options": dict(self.options),
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Task:
        return cls.make(data["scenario"], data["variant"], data["multipliers"], data.get("options"), data.get("seed"))

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> Task:
        """The task of a tidy-table row (its ``scenario_spec``, ``variant``, ``multipliers``,
        ``options`` and ``seed`` columns): ``Task.from_row(df.iloc[k]).run()`` re-runs that row."""
        import pandas as pd

        seed = row.get("seed")
        seed = None if seed is None or bool(pd.isna(seed)) else int(seed)
        return cls.make(
            json.loads(row["scenario_spec"]),
            row["variant"],
            json.loads(row["multipliers"]),
            json.loads(row["options"]),
            seed,
        )

    @property
    def key(self) -> str:
        return hashlib.sha256(canonical_json(self.to_dict()).encode()).hexdigest()

    @property
    def scenario_name(self) -> str:
        return str(self.scenario["name"])

    def problem(self) -> planners.Problem:
        return build_problem(self.scenario, self.seed)

    def run(self) -> planners.Outcome:
        """Run the mechanism in this process and return the full :class:`planners.Outcome`."""
        return planners.run(self.problem(), list(self.multipliers_array()), self.variant, **self.options)

    def multipliers_array(self) -> np.ndarray:
        """``(N, 2)`` array of ``(lambda_Q, lambda_R)``."""
        return np.array([list(v) if isinstance(v, tuple) else [v, v] for v in self.multipliers], dtype=float)


def outcome_numbers(outcome: planners.Outcome) -> dict[str, Any]:
    """The numbers of an outcome a study keeps (per-agent lists and run-level scalars)."""
    result: dict[str, Any] = {name: [float(v) for v in getattr(outcome, name)] for name in AGENT_FIELDS}
    result.update(
        social_valuation=float(outcome.social_valuation),
        min_separation=float(outcome.min_separation),
        min_obstacle_clearance=float(outcome.min_obstacle_clearance),
        safe=bool(outcome.safe),
        central_calls=int(outcome.central_calls),
        status=outcome.status.value,
        message=str(outcome.message),
        pivot_source=list(outcome.pivot_source) if outcome.pivot_source else [],
    )
    return result


def error_numbers(n_agents: int, message: str) -> dict[str, Any]:
    nan = [math.nan] * n_agents
    result: dict[str, Any] = {name: list(nan) for name in AGENT_FIELDS}
    result.update(
        social_valuation=math.nan,
        min_separation=math.nan,
        min_obstacle_clearance=math.nan,
        safe=False,
        central_calls=0,
        status=ERROR_STATUS,
        message=message,
        pivot_source=[],
    )
    return result


def execute_task(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Run one task (a :meth:`Task.to_dict` payload) and return its numbers plus ``elapsed_s`` and ``worker``.

    This is the function every executor backend runs, in this or another process or machine.
    """
    start = time.perf_counter()
    try:
        task = Task.from_dict(payload)
        result = outcome_numbers(task.run())
    except Exception as exc:  # noqa: BLE001 - a task must report, never kill the study
        result = error_numbers(len(payload.get("multipliers", [])), f"{type(exc).__name__}: {exc}")
    result["elapsed_s"] = time.perf_counter() - start
    result["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return result
