"""The outcome of one mechanism run and its JSON form (``"schema": "aam-vcg/outcome/1"``).

JSON identities, checkable from the file alone (:func:`check_outcome_identities`):
costs recomputed from ``executed`` and ``scenario`` agree with ``true_cost``;
``transfer_i = sum_{j != i} reported_cost_j - pivot_cost_i``; ``utility_i = -true_cost_i - transfer_i``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planners.cost import trajectory_cost
from planners.problem import Problem
from planners.results import Allocation
from planners.safety import SafetyReport
from planners.serialization import json_ready, problem_from_dict, problem_to_dict
from planners.status import Status

SCHEMA = "aam-vcg/outcome/1"


def _from_safety(name: str) -> property:
    """A read-only attribute of the outcome that is its safety report's ``name``."""
    return property(lambda self: getattr(self.safety, name), doc=f"``safety.{name}``")


@dataclass(frozen=True, eq=False)
class Outcome:
    """Everything one run of :func:`planners.run` produced.

    Arrays are per agent ``i``: ``states (N, T+1, 4)`` and ``controls (N, T, 2)`` are the
    *executed* trajectories; ``true_cost = J_i(executed, theta_i)``; ``reported_cost =
    J_i(y*, theta~_i)``; ``pivot_cost`` (NaN where the variant has no transfer); ``transfer``;
    ``utility = -true_cost - transfer``.

    ``min_separation`` / ``min_obstacle_clearance`` are measured at the samples,
    ``min_separation_continuous`` / ``min_obstacle_clearance_continuous`` over continuous time
    (exact for the double integrator, :mod:`planners.safety`); ``safety`` has the certified
    lower bounds and says whether the continuous-time margins were part of ``safe``.
    """

    problem: Problem
    variant: str
    multipliers: np.ndarray  # (N, 2): (lambda_Q, lambda_R)
    states: np.ndarray
    controls: np.ndarray
    true_cost: np.ndarray
    reported_cost: np.ndarray
    pivot_cost: np.ndarray
    transfer: np.ndarray
    utility: np.ndarray
    social_valuation: float
    central_calls: int
    status: Status
    message: str
    timings: dict[str, float]
    pivot_source: tuple[str, ...]
    safety: SafetyReport
    allocation: Allocation
    solver_records: tuple = field(default=())

    @property
    def ok(self) -> bool:
        return self.status is Status.OK

    # the verdict and margins are the safety report's (one record, not five copies)
    safe = _from_safety("safe")
    min_separation = _from_safety("min_separation")
    min_obstacle_clearance = _from_safety("min_obstacle_clearance")
    min_separation_continuous = _from_safety("min_separation_continuous")
    min_obstacle_clearance_continuous = _from_safety("min_obstacle_clearance_continuous")

    @property
    def n_agents(self) -> int:
        return self.problem.n_agents

    @property
    def failed_pivots(self) -> tuple[int, ...]:
        """The agents whose leave-one-out run failed (their pivot is the fallback)."""
        return tuple(i for i, source in enumerate(self.pivot_source) if source == "fallback")

    # -- JSON ------------------------------------------------------------------------------------
    def to_dict(self, include_timings: bool = True) -> dict[str, Any]:
        """The outcome JSON of DESIGN section 5 (NaN and +-inf become ``null``: strict JSON)."""
        scalar = bool(np.all(self.multipliers[:, 0] == self.multipliers[:, 1]))
        multipliers = self.multipliers[:, 0].tolist() if scalar else self.multipliers.tolist()
        agents = [
            {
                "true_cost": _num(self.true_cost[i]),
                "reported_cost": _num(self.reported_cost[i]),
                "pivot_cost": _num(self.pivot_cost[i]),
                "transfer": _num(self.transfer[i]),
                "utility": _num(self.utility[i]),
                "pivot_source": self.pivot_source[i] if self.pivot_source else None,
            }
            for i in range(self.n_agents)
        ]
        out = {
            "schema": SCHEMA,
            "scenario": problem_to_dict(self.problem),
            "variant": self.variant,
            "multipliers": multipliers,
            "agents": agents,
            "executed": {"states": _nested(self.states), "controls": _nested(self.controls)},
            "social_valuation": _num(self.social_valuation),
            "min_separation": _num(self.min_separation),
            "min_obstacle_clearance": _num(self.min_obstacle_clearance),
            "min_separation_continuous": _num(self.min_separation_continuous),
            "min_obstacle_clearance_continuous": _num(self.min_obstacle_clearance_continuous),
            "continuous_safety": bool(self.safety.continuous),
            "safe": bool(self.safe),
            "central_calls": int(self.central_calls),
            # the winning candidate's passing order (null: the single documented guess)
            "stage1_order": None if self.allocation.stage1_order is None else list(self.allocation.stage1_order),
            "failed_pivots": list(self.failed_pivots),
            "status": self.status.value,
            "message": self.message,
            "timings": dict(self.timings) if include_timings else {},
        }
        if self.allocation.mixing is not None:
            out["mixing"] = _nested(self.allocation.mixing)
        return out

    def save_json(self, path: str | Path, include_timings: bool = True) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(include_timings), indent=1, allow_nan=False))
        return path


def _num(value) -> float | None:
    """A JSON number; NaN (not computed) and +-inf (e.g. no obstacle to clear) become ``null``."""
    return json_ready(float(value))


def _nested(arr: np.ndarray) -> list:
    """Nested lists with non-finite entries as ``None`` (JSON ``null``)."""
    return json_ready(np.asarray(arr, dtype=float))


def check_outcome_identities(data: dict[str, Any], rtol: float = 1e-9) -> list[str]:
    """Recompute the identities of an outcome JSON dict; returns a list of violations."""
    problems = []
    if data.get("schema") != SCHEMA:
        problems.append(f"schema is {data.get('schema')!r}, expected {SCHEMA!r}")
    problem = problem_from_dict(data["scenario"])
    agents = data["agents"]
    if data["status"] != Status.OK.value:
        return problems
    states = np.array(data["executed"]["states"], dtype=float)
    controls = np.array(data["executed"]["controls"], dtype=float)
    reported = np.array([a["reported_cost"] for a in agents], dtype=float)
    scale = max(1.0, float(np.abs(reported).max()))
    for i, (spec, agent) in enumerate(zip(problem.agents, agents, strict=True)):
        cost = trajectory_cost(states[i], controls[i], spec.goal, spec.Q, spec.Qf, spec.R)
        if abs(cost - agent["true_cost"]) > rtol * max(1.0, abs(cost)):
            problems.append(f"agents[{i}].true_cost {agent['true_cost']} != recomputed {cost}")
        pivot = agent["pivot_cost"]
        expected_t = 0.0 if pivot is None else float(np.sum(np.delete(reported, i)) - pivot)
        if abs(agent["transfer"] - expected_t) > rtol * scale:
            problems.append(f"agents[{i}].transfer {agent['transfer']} != {expected_t}")
        expected_u = -agent["true_cost"] - agent["transfer"]
        if abs(agent["utility"] - expected_u) > rtol * scale:
            problems.append(f"agents[{i}].utility {agent['utility']} != {expected_u}")
    social = -sum(a["true_cost"] for a in agents)
    if abs(data["social_valuation"] - social) > rtol * max(1.0, abs(social)):
        problems.append(f"social_valuation {data['social_valuation']} != {social}")
    return problems
