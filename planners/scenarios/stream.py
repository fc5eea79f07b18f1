"""Streams of arriving aircraft: the ``paper-stream`` family, a compact one for tests, and stream files.

``paper-stream`` (``rate``, ``duration`` or ``n_aircraft``, ``seed``): arrivals of a Poisson process
of ``rate`` per second (exponential gaps from ``t = 0``) until ``duration`` seconds or
``n_aircraft`` aircraft, whichever comes first, through the paper's tunnel with the paper's
dynamics. Each aircraft is drawn as the Monte Carlo sampler draws an agent
(:data:`planners.scenarios.paper.MONTECARLO_RANGES`: start ``x ~ U[30, 50]``, goal
``x ~ U[-50, -30]``, ``y ~ U[-4, 4]`` for both, start velocity components ``~ U[-0.5, 0.5]``, a
true cost scale ``~ U[1, 50]`` on the nominal ``Q, Qf, R``; public reference the nominal type), with
a flight time ``~ U[18, 22]`` s (the nominal case's 18-22 s) on the ``dt`` grid. A draw is
rejected and redrawn when its start or goal is within the family's ``spacing`` (1 m) of the start or
goal of an earlier aircraft still in the air when it arrives (a start or a pad in use; with
``distinct=True``, of every earlier aircraft, so that the stream's aircraft also make one valid batch
problem); the draw order is fixed, so a seed gives one stream.

``compact-stream``: the same on the ``compact`` scenario's 12 m approach (starts ``x ~ U[5, 7]``,
goals ``x ~ U[-7, -5]``, ``y ~ U[-1.5, 1.5]``, flight time ``~ U[3, 4]`` s, nominal weights scaled by
``U[1, 5]``, spacing 0.7 m), fast enough for tests; its small start and goal areas hold about one
arrival a second.

Stream files (JSON, or YAML by extension) have the fields of :func:`planners.streams.stream_to_dict`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planners.errors import ValidationError, finite_number
from planners.problem import Obstacle
from planners.scenarios.files import SUFFIXES, read_mapping, write_data_file
from planners.scenarios.paper import (
    MONTECARLO_RANGES,
    NOMINAL_Q,
    NOMINAL_R,
    PAPER_DYNAMICS,
    PAPER_RADIUS,
    TUNNEL,
    seeded_rng,
)
from planners.streams.data import Arrival, Stream, stream_from_dict, stream_to_dict

#: the ranges of ``paper-stream``: the Monte Carlo sampler's, and the least distance (m) between the
#: starts (goals) of two aircraft in the air at once
PAPER_STREAM_RANGES = {**MONTECARLO_RANGES, "spacing": 1.0}
#: the ranges of ``compact-stream``
COMPACT_RANGES = {
    "start_x": (5.0, 7.0),
    "goal_x": (-7.0, -5.0),
    "y": (-1.5, 1.5),
    "start_velocity": (-0.2, 0.2),
    "cost_scale": (1.0, 5.0),
    "spacing": 0.7,
}
COMPACT_WALLS = (Obstacle(center=(0.0, 2.5), radius=2.0), Obstacle(center=(0.0, -2.5), radius=2.0))


def _count_and_duration(rate, duration, n_aircraft) -> tuple[float, float, int | None]:
    rate = finite_number(rate, "rate", minimum=0.0, strict=True, maximum=1e3)
    if duration is None and n_aircraft is None:
        raise ValidationError("duration", "give a duration (s) or n_aircraft")
    if duration is not None:
        duration = finite_number(duration, "duration", minimum=0.0, strict=True, maximum=1e6)
    if n_aircraft is not None and (
        isinstance(n_aircraft, bool) or not isinstance(n_aircraft, (int, np.integer)) or not 1 <= n_aircraft <= 10**4
    ):
        raise ValidationError("n_aircraft", f"must be an integer in [1, 10000], got {n_aircraft!r}")
    return rate, (np.inf if duration is None else duration), (None if n_aircraft is None else int(n_aircraft))


def draw_stream(
    rng: np.random.Generator,
    *,
    rate: float,
    duration: float | None,
    n_aircraft: int | None,
    ranges: dict,
    flight_time: tuple[float, float],
    obstacles,
    name: str,
    distinct: bool = False,
    max_tries: int = 1000,
) -> Stream:
    """Poisson arrivals of ``rate`` with draws from ``ranges`` (module docstring), rejection included."""
    rate, duration, count = _count_and_duration(rate, duration, n_aircraft)
    dt, arrivals, t = PAPER_DYNAMICS.dt, [], 0.0
    while count is None or len(arrivals) < count:
        t += float(rng.exponential(1.0 / rate))
        if t >= duration:
            break
        arrivals.append(_draw_arrival(rng, t, arrivals, ranges, flight_time, dt, obstacles, distinct, max_tries))
    if not arrivals:
        raise ValidationError("duration", f"no arrival within {duration:g} s at rate {rate:g}/s")
    return Stream(
        arrivals=tuple(arrivals), dynamics=PAPER_DYNAMICS, radius=PAPER_RADIUS, obstacles=tuple(obstacles), name=name
    )


def _draw_arrival(rng, t, earlier, ranges, flight_time, dt, obstacles, distinct, max_tries) -> Arrival:
    probe_stream_fields = dict(dynamics=PAPER_DYNAMICS, radius=PAPER_RADIUS, obstacles=tuple(obstacles))
    for _ in range(max_tries):
        start = [rng.uniform(*ranges["start_x"]), rng.uniform(*ranges["y"]), *rng.uniform(*ranges["start_velocity"], 2)]
        goal = [rng.uniform(*ranges["goal_x"]), rng.uniform(*ranges["y"]), 0.0, 0.0]
        scale = rng.uniform(*ranges["cost_scale"])
        flight = dt * round(rng.uniform(*flight_time) / dt)
        landing = t + flight
        busy = earlier if distinct else [a for a in earlier if a.landing_time >= t]  # in the air when it arrives
        if any(np.linalg.norm(a.x0[:2] - start[:2]) < ranges["spacing"] for a in busy):
            continue
        if any(np.linalg.norm(a.goal[:2] - goal[:2]) < ranges["spacing"] for a in busy):
            continue
        try:
            arrival = Arrival(
                time=t, x0=start, goal=goal, landing_time=landing,
                Q=scale * NOMINAL_Q, Qf=scale * NOMINAL_Q, R=scale * NOMINAL_R,
            )  # fmt: skip
            Stream(arrivals=(arrival,), **probe_stream_fields)  # inside a wall, or too fast: redraw
        except ValidationError:
            continue
        return arrival
    raise RuntimeError(
        f"no valid arrival drawn in {max_tries} tries at t = {t:g} s (the airspace is full: lower the rate)"
    )


def paper_stream(
    rate: float = 0.5,
    duration: float | None = None,
    n_aircraft: int | None = None,
    seed: int = 0,
    distinct: bool = False,
) -> Stream:
    """``paper-stream``: Poisson arrivals through the paper's tunnel (module docstring)."""
    return draw_stream(
        seeded_rng(seed), rate=rate, duration=duration, n_aircraft=n_aircraft, ranges=PAPER_STREAM_RANGES,
        flight_time=(18.0, 22.0), obstacles=TUNNEL, name="paper-stream", distinct=_flag(distinct),
    )  # fmt: skip


def compact_stream(
    rate: float = 1.0, duration: float | None = None, n_aircraft: int | None = 8, seed: int = 0, distinct: bool = False
) -> Stream:
    """``compact-stream``: the same on the compact scenario's short approach (module docstring)."""
    return draw_stream(
        seeded_rng(seed), rate=rate, duration=duration, n_aircraft=n_aircraft, ranges=COMPACT_RANGES,
        flight_time=(3.0, 4.0), obstacles=COMPACT_WALLS, name="compact-stream", distinct=_flag(distinct),
    )  # fmt: skip


def _flag(value) -> bool:
    if not isinstance(value, bool):
        raise ValidationError("distinct", f"must be True or False, got {value!r}")
    return value


#: stream family name -> its function (keyword arguments ``rate``, ``duration``, ``n_aircraft``, ``seed``, ``distinct``)
STREAMS = {"paper-stream": paper_stream, "compact-stream": compact_stream}


def is_stream_file(name: str | Path) -> bool:
    return Path(name).suffix.lower() in SUFFIXES


def get_stream(name: str | Path, **kwargs) -> Stream:
    """A stream by family name (with its keyword arguments) or from a stream file."""
    if str(name) in STREAMS:
        return STREAMS[str(name)](**kwargs)
    if is_stream_file(name):
        if kwargs:
            raise ValidationError(sorted(kwargs)[0], "a stream file takes no options")
        return load_stream(name)
    raise ValidationError(
        "stream", f"unknown stream {str(name)!r} (known: {', '.join(STREAMS)}, or a .json/.yaml file)"
    )


def load_stream(path: str | Path, allow_unknown_keys: bool = False) -> Stream:
    """Read a stream file (JSON or YAML); an unknown key is an error naming it and the nearest known one."""
    data = read_mapping(path, "stream")
    if isinstance(data, dict) and isinstance(data.get("stream"), dict):
        data = data["stream"]  # a stream outcome JSON: its stream block
    return stream_from_dict(data, allow_unknown_keys=allow_unknown_keys)


def save_stream(stream: Stream, path: str | Path) -> Path:
    """Write ``stream`` as JSON or YAML (by extension)."""
    return write_data_file(stream_to_dict(stream), path)
