"""The outcome of one mechanism run and its JSON form (``"schema": "aam-vcg/outcome/1"``).

JSON identities, checkable from the file alone (:func:`check_outcome_identities`):
costs recomputed from ``executed`` and ``scenario`` agree with ``true_cost``;
``transfer_i = sum_{j != i} reported_cost_j - pivot_cost_i``; ``utility_i = -true_cost_i - transfer_i``.
The file also records the software it was computed with (:func:`software_versions`), and
:func:`outcome_differences` says how far two outcome files of one case differ (on two machines,
or at two commits).

Over 350 lines: the outcome, its file, the checks of one file and the comparison of two are one
subject (the outcome file), kept together.
"""

from __future__ import annotations

import functools
import json
import platform
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import metadata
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
        """The outcome JSON of docs/design.md#public-surface (NaN and +-inf become ``null``: strict JSON)."""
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
            "versions": software_versions(),
        }
        if self.allocation.mixing is not None:
            out["mixing"] = _nested(self.allocation.mixing)
        return out

    def save_json(self, path: str | Path, include_timings: bool = True) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(include_timings), indent=1, allow_nan=False))
        return path


#: PIQP's compiled modules (its Python package loads one by the CPU's instruction set) and their names
_PIQP_MODULES = {"piqp.piqp_python_avx512": "avx512", "piqp.piqp_python_avx2": "avx2", "piqp.piqp_python": "generic"}


def software_versions() -> dict[str, Any]:
    """The versions whose floating-point paths set the last digits of a run: Python, numpy, scipy,
    CasADi and PIQP; the module PIQP loaded (``avx512``, ``avx2`` or ``generic``: it picks one by
    the CPU); numpy's SIMD targets in use (``numpy.show_runtime()``'s ``found``); the machine type.
    A version is None where the distribution is not installed. (A new dict each call, read once
    per process.)"""
    return json.loads(_software_versions())


@functools.cache
def _software_versions() -> str:
    import casadi  # noqa: F401  (loaded by the solvers already: what they run with)
    import piqp  # noqa: F401

    out: dict[str, Any] = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "casadi", "piqp"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["piqp_instruction_set"] = next((isa for module, isa in _PIQP_MODULES.items() if module in sys.modules), None)
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy < 2: the same attributes under numpy.core
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    out["numpy_simd"] = [feature for feature in __cpu_dispatch__ if __cpu_features__.get(feature)]
    out["machine"] = platform.machine()
    return json.dumps(out)


def _num(value) -> float | None:
    """A JSON number; NaN (not computed) and +-inf (e.g. no obstacle to clear) become ``null``."""
    return json_ready(float(value))


def _nested(arr: np.ndarray) -> list:
    """Nested lists with non-finite entries as ``None`` (JSON ``null``)."""
    return json_ready(np.asarray(arr, dtype=float))


#: statuses with an allocation and executed trajectories: every number is there and checkable
_ALLOCATED = (Status.OK.value, Status.PIVOT_FAILED.value, Status.UNSAFE.value)
#: statuses without an allocation: no number at all
_NO_ALLOCATION = (Status.STAGE1_FAILED.value, Status.CORRIDOR_FAILED.value, Status.FINAL_INFEASIBLE.value)


def _float(value) -> float:
    """A JSON number as a float; ``null`` (not computed) as NaN."""
    return float("nan") if value is None else float(value)


def check_outcome_identities(data: dict[str, Any], rtol: float = 1e-9) -> list[str]:
    """Recompute the identities of an outcome JSON dict; returns a list of violations (empty: consistent).

    Per status (docs/design.md#public-surface, docs/reliability.md):

    - ``ok``, ``pivot_failed``, ``unsafe`` (an allocation was executed): every number is finite, the
      true costs recompute from ``executed`` and ``scenario``, ``transfer_i == sum_{j != i}
      reported_cost_j - pivot_cost_i`` (zero where ``pivot_cost`` is null: no transfer),
      ``utility_i == -true_cost_i - transfer_i`` and ``social_valuation == -sum_i true_cost_i``;
      ``safe`` is true for ``ok`` and ``pivot_failed``, false for ``unsafe``. ``pivot_failed`` names
      its failed pivots (``failed_pivots``, the agents whose ``pivot_source`` is ``"fallback"``) and
      each of them holds the documented fallback pivot, the others' reported cost in ``y*`` (so
      its transfer is zero); an ``ok`` outcome has no fallback pivot.
    - ``execution_failed``: the allocation's reported costs and transfers are kept (and their
      identity holds); true costs, utilities, the social valuation and the executed trajectories
      are null; ``safe`` is false.
    - ``stage1_failed``, ``corridor_failed``, ``final_infeasible``: no number at all (every per-agent
      number, the social valuation and the trajectories are null); ``safe`` is false.
    """
    problems: list[str] = []
    if data.get("schema") != SCHEMA:
        problems.append(f"schema is {data.get('schema')!r}, expected {SCHEMA!r}")
    problem = problem_from_dict(data["scenario"])
    agents = data["agents"]
    status = data.get("status")
    if status not in {s.value for s in Status}:
        return [*problems, f"status {status!r} is not one of {[s.value for s in Status]}"]
    if len(agents) != problem.n_agents:
        return [*problems, f"{len(agents)} agents, the scenario has {problem.n_agents}"]
    states = np.array(data["executed"]["states"], dtype=float)
    controls = np.array(data["executed"]["controls"], dtype=float)
    number = {k: np.array([_float(a[k]) for a in agents]) for k in ("true_cost", "reported_cost", "pivot_cost")}
    number["transfer"] = np.array([_float(a["transfer"]) for a in agents])
    number["utility"] = np.array([_float(a["utility"]) for a in agents])
    social = _float(data.get("social_valuation"))
    safe = data.get("safe")
    if status in _ALLOCATED:
        if safe is not (status != Status.UNSAFE.value):
            problems.append(f"safe is {safe!r} for status {status!r}")
        if not (np.all(np.isfinite(states)) and np.all(np.isfinite(controls))):
            problems.append(f"executed trajectories are not all finite for status {status!r}")
        for name in ("true_cost", "reported_cost", "transfer", "utility"):
            if not np.all(np.isfinite(number[name])):
                problems.append(f"{name} is not finite for every agent (status {status!r})")
        problems += _cost_identities(problem, states, controls, number, rtol)
        problems += _transfer_identities(number, rtol)
        problems += _utility_identities(number, social, rtol)
        problems += _pivot_sources(data, number, status, rtol)
    elif status == Status.EXECUTION_FAILED.value:
        if safe is not False:
            problems.append(f"safe is {safe!r} for status {status!r}")
        for name in ("true_cost", "utility"):
            if not np.all(np.isnan(number[name])):
                problems.append(f"{name} is a number for status {status!r} (expected null)")
        if not np.isnan(social):
            problems.append(f"social_valuation is a number for status {status!r} (expected null)")
        if not np.all(np.isnan(states)):
            problems.append(f"executed states are numbers for status {status!r} (expected null)")
        if not np.all(np.isfinite(number["reported_cost"])):
            problems.append(f"reported_cost is not finite for every agent (status {status!r}: the allocation is kept)")
        problems += _transfer_identities(number, rtol)
    else:  # no allocation
        if safe is not False:
            problems.append(f"safe is {safe!r} for status {status!r}")
        for name, values in number.items():
            if not np.all(np.isnan(values)):
                problems.append(f"{name} is a number for status {status!r} (expected null)")
        if not np.isnan(social):
            problems.append(f"social_valuation is a number for status {status!r} (expected null)")
        if not (np.all(np.isnan(states)) and np.all(np.isnan(controls))):
            problems.append(f"executed trajectories are numbers for status {status!r} (expected null)")
    return problems


def _scale(number: dict[str, np.ndarray]) -> float:
    reported = number["reported_cost"]
    return max(1.0, float(np.nanmax(np.abs(reported)))) if np.any(np.isfinite(reported)) else 1.0


def _cost_identities(problem: Problem, states, controls, number, rtol: float) -> list[str]:
    out = []
    for i, spec in enumerate(problem.agents):
        cost = trajectory_cost(states[i], controls[i], spec.goal, spec.Q, spec.Qf, spec.R)
        if not abs(cost - number["true_cost"][i]) <= rtol * max(1.0, abs(cost)):
            out.append(f"agents[{i}].true_cost {number['true_cost'][i]} != recomputed {cost}")
    return out


def _transfer_identities(number: dict[str, np.ndarray], rtol: float) -> list[str]:
    out, reported, scale = [], number["reported_cost"], _scale(number)
    for i, pivot in enumerate(number["pivot_cost"]):
        expected = 0.0 if np.isnan(pivot) else float(np.sum(np.delete(reported, i)) - pivot)
        if not abs(number["transfer"][i] - expected) <= rtol * scale:
            out.append(f"agents[{i}].transfer {number['transfer'][i]} != {expected}")
    return out


def _utility_identities(number: dict[str, np.ndarray], social: float, rtol: float) -> list[str]:
    out, scale = [], _scale(number)
    for i, (true_cost, transfer) in enumerate(zip(number["true_cost"], number["transfer"], strict=True)):
        expected = -true_cost - transfer
        if not abs(number["utility"][i] - expected) <= rtol * scale:
            out.append(f"agents[{i}].utility {number['utility'][i]} != {expected}")
    expected_social = -float(np.sum(number["true_cost"]))
    if not abs(social - expected_social) <= rtol * max(1.0, abs(expected_social)):
        out.append(f"social_valuation {social} != {expected_social}")
    return out


def _pivot_sources(data: dict[str, Any], number: dict[str, np.ndarray], status: str, rtol: float) -> list[str]:
    """``failed_pivots`` against the per-agent ``pivot_source`` and the fallback pivot's value."""
    out = []
    sources = [a.get("pivot_source") for a in data["agents"]]
    fallback = [i for i, source in enumerate(sources) if source == "fallback"]
    failed = list(data.get("failed_pivots", fallback))
    if failed != fallback:
        out.append(f"failed_pivots {failed} != the agents whose pivot_source is 'fallback' {fallback}")
    if status == Status.PIVOT_FAILED.value and not failed:
        out.append("status 'pivot_failed' without a failed pivot")
    if status == Status.OK.value and failed:
        out.append(f"status 'ok' with failed pivots {failed}")
    reported, scale = number["reported_cost"], _scale(number)
    for i in failed:
        others = float(np.sum(np.delete(reported, i)))
        if not abs(number["pivot_cost"][i] - others) <= rtol * scale:
            out.append(f"agents[{i}].pivot_cost {number['pivot_cost'][i]} != the fallback pivot {others}")
    return out


# -- two outcome files of one case ----------------------------------------------------------------------------
#: the outcome JSON fields two runs of one case share exactly on every machine: what was run, the
#: status, the verdict, the counts and the choices (a different passing order is another local optimum)
EXACT_FIELDS = (
    "schema",
    "variant",
    "multipliers",
    "status",
    "safe",
    "continuous_safety",
    "central_calls",
    "stage1_order",
    "failed_pivots",
)
#: the per-agent numbers of :func:`outcome_differences`, each relative to ``|V|``
AGENT_NUMBERS = ("true_cost", "reported_cost", "pivot_cost", "transfer", "utility")
#: the safety margins of :func:`outcome_differences` (metres)
MARGINS = ("min_separation", "min_obstacle_clearance", "min_separation_continuous", "min_obstacle_clearance_continuous")


def _largest_difference(a, b) -> float:
    """``max |a - b|`` over the entries of two nested lists (``null`` is NaN; NaN against NaN is 0,
    NaN against a number or different shapes ``inf``)."""
    x, y = np.atleast_1d(np.array(a, dtype=float)), np.atleast_1d(np.array(b, dtype=float))
    if x.shape != y.shape:
        return float("inf")
    with np.errstate(invalid="ignore"):
        diff = np.abs(x - y)
    diff[np.isnan(x) & np.isnan(y)] = 0.0
    diff[np.isnan(diff)] = np.inf
    return float(diff.max(initial=0.0))


def _numbers(value) -> list[float]:
    """The numbers of a JSON value in document order (``null`` as NaN)."""
    if isinstance(value, Mapping):
        return [x for key in sorted(value) for x in _numbers(value[key])]
    if isinstance(value, (list, tuple)):
        return [x for item in value for x in _numbers(item)]
    if value is None:
        return [float("nan")]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [float(value)]
    return []


def outcome_differences(reference: Mapping[str, Any], other: Mapping[str, Any]) -> dict[str, Any]:
    """How far ``other`` is from ``reference``, two outcome JSON dicts of one case.

    - ``exact``: the fields of :data:`EXACT_FIELDS`, ``agents[].pivot_source`` and the scenario's
      non-numeric data (name, counts) that differ (empty: none);
    - ``scenario``: the largest difference of the scenario's numbers relative to ``max(1, |x|)``;
    - ``valuation`` and each of :data:`AGENT_NUMBERS`: the largest absolute difference relative to
      ``|V|``, the reference's social valuation (1 when it has none);
    - ``position`` (m), ``velocity`` (m/s), ``control`` (m/s^2): of the executed trajectories;
    - ``margin`` (m): the largest difference of :data:`MARGINS`;
    - ``mixing``: the largest difference of the allocation's split ``mu``.

    A number against a ``null`` (or arrays of different shapes) is ``inf``; ``null`` against
    ``null`` is 0."""
    exact = [name for name in EXACT_FIELDS if reference.get(name) != other.get(name)]
    sources = [[agent.get("pivot_source") for agent in data.get("agents", [])] for data in (reference, other)]
    if sources[0] != sources[1]:
        exact.append("pivot_source")
    scenario_a, scenario_b = reference.get("scenario", {}), other.get("scenario", {})
    scenario = float("inf")
    if _skeleton(scenario_a) != _skeleton(scenario_b):
        exact.append("scenario")
    else:
        x, y = np.array(_numbers(scenario_a)), np.array(_numbers(scenario_b))
        size = np.maximum(1.0, np.abs(x))  # each number relative to itself (1 below 1)
        scenario = _largest_difference(x / size, y / size)
    social = reference.get("social_valuation")
    scale = abs(social) if social else 1.0
    out: dict[str, Any] = {"exact": exact, "scenario": scenario}
    out["valuation"] = _largest_difference(social, other.get("social_valuation")) / scale
    for name in AGENT_NUMBERS:
        values = [[agent.get(name) for agent in data.get("agents", [])] for data in (reference, other)]
        out[name] = _largest_difference(*values) / scale
    states = [np.array(data["executed"]["states"], dtype=float) for data in (reference, other)]
    if states[0].shape == states[1].shape:
        out["position"] = _largest_difference(states[0][..., :2], states[1][..., :2])
        out["velocity"] = _largest_difference(states[0][..., 2:], states[1][..., 2:])
    else:
        out["position"] = out["velocity"] = float("inf")
    out["control"] = _largest_difference(reference["executed"]["controls"], other["executed"]["controls"])
    out["margin"] = max(_largest_difference(reference.get(name), other.get(name)) for name in MARGINS)
    out["mixing"] = _largest_difference(reference.get("mixing"), other.get("mixing"))
    return out


def _skeleton(value) -> Any:
    """A JSON value with every number replaced by 0: its structure and its non-numeric data."""
    if isinstance(value, Mapping):
        return {key: _skeleton(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_skeleton(item) for item in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return 0
    return value
