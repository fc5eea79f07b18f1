"""Problems to and from plain dictionaries (the ``scenario`` block of the outcome JSON).

A key :func:`problem_from_dict` does not know (a misspelt ``vmax`` for ``v_max``) is an error naming
the key and the nearest known one, not a default silently used instead; ``allow_unknown_keys=True``
reads a dictionary that carries extra data of its own.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from planners.errors import ValidationError
from planners.problem import AgentSpec, Dynamics, MovingObstacle, Obstacle, Problem

#: the keys of a scenario mapping, of each of its agents, of an agent's P6 reference and of each obstacle
SCENARIO_KEYS = (
    "name", "dt", "radius", "v_max", "u_max", "separation_margin", "obstacles", "agents", "horizon_steps",
    "moving_obstacles",
)  # fmt: skip
AGENT_KEYS = ("x0", "goal", "landing_step", "Q", "Qf", "R", "reference")
REFERENCE_KEYS = ("Q", "Qf", "R")
OBSTACLE_KEYS = ("center", "radius")
#: the keys of each moving obstacle (an aircraft on a known trajectory)
MOVING_OBSTACLE_KEYS = ("states", "label")


def _check_keys(data, known: tuple[str, ...], where: str) -> None:
    """Refuse a key of the mapping ``data`` that is not in ``known``, naming it and the nearest known key."""
    if not isinstance(data, Mapping):
        return  # the caller's own check names what was expected
    for key in data:
        if key in known:
            continue
        name = str(key)
        lowered = {k.lower(): k for k in known}
        close = difflib.get_close_matches(name.lower(), list(lowered), n=1)
        hint = f"did you mean {lowered[close[0]]!r}?" if close else f"expected one of {', '.join(known)}"
        shown = name if name.isprintable() else repr(name)  # a control character would break the line
        raise ValidationError(f"{where}{shown}", f"unknown key; {hint}")


def scenario_digest(problem: Problem, **extra: Any) -> str:
    """SHA-256 of the scenario's data (not its name) and ``extra`` (JSON-ready): the key of what
    depends on the scenario alone (P6's range, the leave-one-out reference starts)."""
    scenario = problem_to_dict(problem)
    scenario.pop("name")
    text = json.dumps({"scenario": scenario, **extra}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def problem_to_dict(problem: Problem) -> dict[str, Any]:
    """Everything needed to rebuild ``problem``, as JSON-ready lists and numbers (``moving_obstacles``
    only when it has some)."""
    data = {
        "name": problem.name,
        **airspace_to_dict(problem.dynamics, problem.radius, problem.separation_margin, problem.obstacles),
        "agents": [
            {
                "x0": a.x0.tolist(),
                "goal": a.goal.tolist(),
                "landing_step": a.landing_step,
                "Q": a.Q.tolist(),
                "Qf": a.Qf.tolist(),
                "R": a.R.tolist(),
                # the public P6 reference, written only when the scenario sets one
                **({} if a.reference is None else {"reference": _reference_to_dict(a.reference)}),
            }
            for a in problem.agents
        ],
        "horizon_steps": problem.horizon_steps,
    }
    if problem.moving_obstacles:
        data["moving_obstacles"] = [{"states": m.states.tolist(), "label": m.label} for m in problem.moving_obstacles]
    return data


def airspace_to_dict(dynamics: Dynamics, radius: float, separation_margin: float, obstacles) -> dict[str, Any]:
    """The airspace keys a scenario and a stream file share: ``dt``, ``radius``, ``v_max``, ``u_max``,
    ``separation_margin`` and the static ``obstacles``."""
    return {
        "dt": dynamics.dt,
        "radius": radius,
        "v_max": dynamics.v_max,
        "u_max": dynamics.u_max,
        "separation_margin": separation_margin,
        "obstacles": [{"center": o.center.tolist(), "radius": o.radius} for o in obstacles],
    }


def airspace_from_dict(data: Mapping[str, Any], check_keys: Callable[..., None]) -> dict[str, Any]:
    """The fields ``dynamics``, ``radius``, ``obstacles`` and ``separation_margin`` of a scenario or
    stream mapping (the defaults of :func:`airspace_to_dict`'s keys where absent); an obstacle's
    unknown key goes to ``check_keys``, and an error names the obstacle (``obstacles[1].radius``)."""
    obstacles = []
    for j, obs in enumerate(_sequence(data.get("obstacles", []), "obstacles")):
        check_keys(obs, OBSTACLE_KEYS, f"obstacles[{j}].")
        try:
            center, radius = _field(obs, "center", f"obstacles[{j}]."), _field(obs, "radius", f"obstacles[{j}].")
            obstacles.append(Obstacle(center=center, radius=radius))
        except ValidationError as exc:
            raise ValidationError(f"obstacles[{j}].{exc.field.split('.')[-1]}", exc.reason) from None
    return {
        "dynamics": Dynamics(dt=data.get("dt", 0.1), v_max=data.get("v_max", 10.5), u_max=data.get("u_max", 22.5)),
        "radius": data.get("radius", 0.3),
        "obstacles": tuple(obstacles),
        "separation_margin": data.get("separation_margin", 1e-3),
    }


def _reference_to_dict(reference) -> dict[str, Any]:
    return {name: m.tolist() for name, m in zip(("Q", "Qf", "R"), reference, strict=True)}


def _reference_from_dict(value, where: str):
    """``{"Q", "Qf" (default Q), "R"}`` -> ``(Q, Qf, R)``, or None when absent."""
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ValidationError(f"{where}reference", "expected a mapping with Q, Qf and R")
    Q = _matrix(_field(value, "Q", f"{where}reference."), "reference.Q")
    return (
        Q,
        _matrix(value.get("Qf", value.get("Q")), "reference.Qf"),
        _matrix(_field(value, "R", f"{where}reference."), "reference.R"),
    )


def _field(data: Mapping, key: str, where: str):
    if not isinstance(data, Mapping):
        raise ValidationError(where.rstrip(".") or "scenario", f"expected a mapping, got {type(data).__name__}")
    if key not in data:
        raise ValidationError(f"{where}{key}", "missing")
    return data[key]


def _sequence(value, name: str) -> list:
    """A JSON/YAML list (of agents or obstacles), or a ValidationError naming ``name``."""
    if not isinstance(value, (list, tuple)):
        raise ValidationError(name, f"expected a list, got {type(value).__name__}")
    return list(value)


def _matrix(value, name: str) -> np.ndarray:
    """Accept a full matrix or a list of diagonal entries."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValidationError(name, f"not a numeric matrix or diagonal: {value!r}") from None
    if arr.ndim == 1:
        return np.diag(arr)
    return arr


def problem_from_dict(data: Mapping[str, Any], allow_unknown_keys: bool = False) -> Problem:
    """Rebuild a :class:`Problem`; errors name the field (``agents[1].Q``). A key that is not one of
    :data:`SCENARIO_KEYS` (or, in an agent, :data:`AGENT_KEYS`; in its reference,
    :data:`REFERENCE_KEYS`; in an obstacle, :data:`OBSTACLE_KEYS`) is an error naming it and the
    nearest known key, unless ``allow_unknown_keys``."""
    if not isinstance(data, Mapping):
        raise ValidationError("scenario", f"expected a mapping, got {type(data).__name__}")
    check_keys = (lambda *args: None) if allow_unknown_keys else _check_keys
    check_keys(data, SCENARIO_KEYS, "")
    agents = []
    for i, spec in enumerate(_sequence(_field(data, "agents", ""), "agents")):
        where = f"agents[{i}]."
        check_keys(spec, AGENT_KEYS, where)
        if isinstance(spec, Mapping):
            check_keys(spec.get("reference"), REFERENCE_KEYS, f"{where}reference.")
        try:
            agents.append(
                AgentSpec(
                    x0=_field(spec, "x0", where),
                    goal=_field(spec, "goal", where),
                    landing_step=_field(spec, "landing_step", where),
                    Q=_matrix(_field(spec, "Q", where), "Q"),
                    Qf=_matrix(spec.get("Qf", spec.get("Q")), "Qf"),
                    R=_matrix(_field(spec, "R", where), "R"),
                    reference=_reference_from_dict(spec.get("reference"), where),
                )
            )
        except ValidationError as exc:
            if exc.field.startswith("agents["):
                raise
            raise ValidationError(f"agents[{i}].{exc.field}", exc.reason) from None
    moving = []
    for j, spec in enumerate(_sequence(data.get("moving_obstacles", []), "moving_obstacles")):
        check_keys(spec, MOVING_OBSTACLE_KEYS, f"moving_obstacles[{j}].")
        where = f"moving_obstacles[{j}]."
        try:
            moving.append(MovingObstacle(states=_field(spec, "states", where), label=spec.get("label", "")))
        except ValidationError as exc:
            raise ValidationError(f"{where}{exc.field.split('.')[-1]}", exc.reason) from None
    return Problem(
        agents=tuple(agents),
        **airspace_from_dict(data, check_keys),
        name=str(data.get("name", "custom")),
        horizon_steps=data.get("horizon_steps"),
        moving_obstacles=tuple(moving),
    )


def json_ready(value: Any) -> Any:
    """``value`` as strict JSON data: every non-finite float (NaN: not computed; +-inf: e.g. no
    obstacle to clear) becomes ``None`` (``null``), numpy arrays nested lists, numpy scalars Python
    numbers; dicts, lists and tuples are converted item by item, anything else is returned as is."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f":
            return np.where(np.isfinite(value), value, None).tolist()
        return json_ready(value.tolist())
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, Mapping):
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    return value
