"""Stream data: aircraft that keep arriving through one airspace, validated up front.

An :class:`Arrival` is one aircraft: the time ``a_i`` (s) at which it reaches its entry state
``x0_i``, its goal (a rest state), its requested landing time ``l_i`` (s), its private type
``theta_i = (Q_i, Qf_i, R_i)`` and its public reference type (P6's; ``None``: the paper's nominal).
Its *flight time* is ``D_i = l_i - a_i``, on the step grid: ``L_i = ceil(D_i / dt)`` steps.
A :class:`Stream` is the arrivals, in time order, and the airspace they share (dynamics, radius,
walls, separation margin), the fields of a scenario without its agents.

Every arrival is checked when the stream is built exactly as an agent of a scenario is (a
one-agent :class:`planners.Problem` with landing step ``L_i``: weights, the walls, the speed
needed to land in time), and errors name the arrival (``arrivals[3].goal``). Conflicts between
aircraft depend on the rounds and are handled there (:mod:`planners.streams.rounds`).

Stream files (:func:`stream_to_dict` / :func:`stream_from_dict`) have the scenario file's airspace
keys and ``arrivals: [{time, x0, goal, landing_time, Q, Qf, R, reference}]``; an unknown key is an
error naming it and the nearest known one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planners.errors import ValidationError, finite_number
from planners.problem import AgentSpec, Dynamics, Obstacle, Problem
from planners.serialization import (
    REFERENCE_KEYS,
    _check_keys,
    _field,
    _matrix,
    _reference_from_dict,
    _reference_to_dict,
    _sequence,
    airspace_from_dict,
    airspace_to_dict,
)

#: s: the latest arrival or landing time (a year: far beyond any stream, far inside double precision)
TIME_LIMIT = 3.2e7
#: the keys of a stream mapping and of each of its arrivals
STREAM_KEYS = ("name", "dt", "radius", "v_max", "u_max", "separation_margin", "obstacles", "arrivals")
ARRIVAL_KEYS = ("time", "x0", "goal", "landing_time", "Q", "Qf", "R", "reference")


@dataclass(frozen=True, eq=False)
class Arrival:
    """One aircraft of a stream: it reaches ``x0`` at ``time`` (s) and asks to land at ``goal`` at
    ``landing_time`` (s); ``theta = (Q, Qf, R)`` is private, ``reference`` public (module docstring)."""

    time: float
    x0: np.ndarray
    goal: np.ndarray
    landing_time: float
    Q: np.ndarray
    Qf: np.ndarray
    R: np.ndarray
    reference: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __post_init__(self) -> None:
        time = finite_number(self.time, "time", minimum=0.0, maximum=TIME_LIMIT)
        landing = finite_number(self.landing_time, "landing_time", minimum=0.0, maximum=TIME_LIMIT)
        if not landing > time:
            raise ValidationError("landing_time", f"must be after the arrival time {time:g} s, got {landing:g} s")
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "landing_time", landing)
        spec = self.spec(1)  # the agent's own checks (shapes, PSD weights, rest goal, reference)
        for name in ("x0", "goal", "Q", "Qf", "R", "reference"):
            object.__setattr__(self, name, getattr(spec, name))

    @property
    def flight_time(self) -> float:
        """``D_i = l_i - a_i`` (s)."""
        return self.landing_time - self.time

    def flight_steps(self, dt: float) -> int:
        """``L_i = ceil(D_i / dt)`` (a flight time within 1e-9 of a whole number of steps is that number)."""
        return max(1, math.ceil(self.flight_time / dt - 1e-9))

    def spec(self, landing_step: int) -> AgentSpec:
        """The aircraft as an agent of a round that lands ``landing_step`` steps after the round starts."""
        return AgentSpec(
            x0=self.x0, goal=self.goal, landing_step=landing_step, Q=self.Q, Qf=self.Qf, R=self.R,
            reference=self.reference,
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class Stream:
    """Arrivals through one airspace (module docstring); ``arrivals`` in non-decreasing time order."""

    arrivals: tuple[Arrival, ...]
    dynamics: Dynamics = field(default_factory=Dynamics)
    radius: float = 0.3
    obstacles: tuple[Obstacle, ...] = ()
    separation_margin: float = 1e-3
    name: str = "stream"

    def __post_init__(self) -> None:
        object.__setattr__(self, "arrivals", tuple(self.arrivals))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "name", str(self.name))
        if not self.arrivals:
            raise ValidationError("arrivals", "at least one arrival is required")
        if not isinstance(self.dynamics, Dynamics):
            raise ValidationError("dynamics", f"must be a Dynamics, got {type(self.dynamics).__name__}")
        for i, arrival in enumerate(self.arrivals):
            if not isinstance(arrival, Arrival):
                raise ValidationError(f"arrivals[{i}]", f"must be an Arrival, got {type(arrival).__name__}")
            if i and arrival.time < self.arrivals[i - 1].time:
                raise ValidationError(
                    f"arrivals[{i}].time",
                    f"arrivals must be in time order: {arrival.time:g} s < {self.arrivals[i - 1].time:g} s before it",
                )
            try:  # the scenario checks of one agent: radius, margin, walls, the speed to land in time
                self.airspace((self.agent(i),))
            except ValidationError as exc:
                name = exc.field.split(".", 1)[1] if exc.field.startswith("agents[") else exc.field
                name = "landing_time" if name == "landing_step" else name
                where = name if name in ("radius", "separation_margin") else f"arrivals[{i}].{name}"
                raise ValidationError(where, exc.reason) from None

    @property
    def n_aircraft(self) -> int:
        return len(self.arrivals)

    def agent(self, aircraft: int) -> AgentSpec:
        """Aircraft ``aircraft`` as an agent of a round that starts at its arrival: landing step its flight's."""
        arrival = self.arrivals[aircraft]
        return arrival.spec(arrival.flight_steps(self.dynamics.dt))

    def airspace(self, agents, moving_obstacles=(), horizon_steps: int | None = None, name: str = "") -> Problem:
        """A :class:`planners.Problem` of ``agents`` in this stream's airspace."""
        return Problem(
            agents=tuple(agents), dynamics=self.dynamics, radius=self.radius, obstacles=self.obstacles,
            separation_margin=self.separation_margin, name=name or self.name, horizon_steps=horizon_steps,
            moving_obstacles=tuple(moving_obstacles),
        )  # fmt: skip

    def horizon_steps(self) -> int:
        """``H = max_i L_i``: the horizon of every round (one shape for every round's solvers)."""
        return max(a.flight_steps(self.dynamics.dt) for a in self.arrivals)


# -- files -------------------------------------------------------------------------------------------
def stream_to_dict(stream: Stream) -> dict[str, Any]:
    """Everything needed to rebuild ``stream``, as JSON-ready lists and numbers."""
    return {
        "name": stream.name,
        **airspace_to_dict(stream.dynamics, stream.radius, stream.separation_margin, stream.obstacles),
        "arrivals": [
            {
                "time": a.time,
                "x0": a.x0.tolist(),
                "goal": a.goal.tolist(),
                "landing_time": a.landing_time,
                "Q": a.Q.tolist(),
                "Qf": a.Qf.tolist(),
                "R": a.R.tolist(),
                **({} if a.reference is None else {"reference": _reference_to_dict(a.reference)}),
            }
            for a in stream.arrivals
        ],
    }


def stream_from_dict(data: Mapping[str, Any], allow_unknown_keys: bool = False) -> Stream:
    """Rebuild a :class:`Stream`; errors name the field (``arrivals[1].landing_time``). A key that is
    not one of :data:`STREAM_KEYS` (in an arrival :data:`ARRIVAL_KEYS`, in its reference ``Q, Qf, R``,
    in an obstacle ``center, radius``) is an error naming it, unless ``allow_unknown_keys``."""
    if not isinstance(data, Mapping):
        raise ValidationError("stream", f"expected a mapping, got {type(data).__name__}")
    check_keys = (lambda *args: None) if allow_unknown_keys else _check_keys
    check_keys(data, STREAM_KEYS, "")
    arrivals = []
    for i, spec in enumerate(_sequence(_field(data, "arrivals", ""), "arrivals")):
        where = f"arrivals[{i}]."
        check_keys(spec, ARRIVAL_KEYS, where)
        if isinstance(spec, Mapping):
            check_keys(spec.get("reference"), REFERENCE_KEYS, f"{where}reference.")
        try:
            arrivals.append(
                Arrival(
                    time=_field(spec, "time", where),
                    x0=_field(spec, "x0", where),
                    goal=_field(spec, "goal", where),
                    landing_time=_field(spec, "landing_time", where),
                    Q=_matrix(_field(spec, "Q", where), "Q"),
                    Qf=_matrix(spec.get("Qf", spec.get("Q")), "Qf"),
                    R=_matrix(_field(spec, "R", where), "R"),
                    reference=_reference_from_dict(spec.get("reference"), where),
                )
            )
        except ValidationError as exc:
            if exc.field.startswith("arrivals["):
                raise
            raise ValidationError(f"{where}{exc.field}", exc.reason) from None
    return Stream(
        arrivals=tuple(arrivals),
        **airspace_from_dict(data, check_keys),
        name=str(data.get("name", "stream")),
    )
