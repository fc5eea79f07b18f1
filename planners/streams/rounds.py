"""Rounds of a stream: when they happen, which aircraft they allocate, and each round's problem.

**Time.** The stream runs on the step grid ``t = g dt`` (``g`` the *global step*). A round at
step ``G`` solves a :class:`planners.Problem` in *local* time ``k = g - G``, over the stream's
horizon ``H = max_i L_i`` (:meth:`planners.streams.data.Stream.horizon_steps`), the same for every
round so that every round of a size shares its solvers.

**When** (:class:`RoundRule`): every ``period`` seconds (rounds at ``t = 0, period, 2 period, ...``)
or every ``every`` arrivals (a round at the arrival, rounded up to the grid, that brings the
waiting aircraft to ``every``; a last round at the last arrival; then, while aircraft still wait,
one every ``retry`` seconds). A round with nobody waiting is skipped.

**Who.** The aircraft that arrived by the round's time and are not allocated yet *wait* for it; the
round takes them in arrival order (ties by index), at most ``max_agents``. Aircraft allocated in
earlier rounds are *committed*: each is a :class:`planners.MovingObstacle` of the round (its
executed states, cut to the round's window) until its landing step, after which it has left.

**Entry and landing.** A waiting aircraft holds at its entry state, outside the planned airspace,
until the round that allocates it; in that round it starts at ``x0`` at the round's time and lands
its flight time ``L_i`` steps later (its requested landing time moves by the wait: at most a period
without holds). In the round it rests at its goal from its landing step to ``H``, as in a batch; in
the stream it leaves the airspace at its landing step.

**Holds.** A waiting aircraft is *held* (it waits for the next round) when the round's commitments
or the aircraft already taken leave it no valid start: a committed aircraft within
``hold_clearance`` (default ``2 (2r + delta)``) of its entry position during the first
``hold_window`` seconds, a committed aircraft at its goal after its landing step, or an aircraft
taken before it whose start or goal is within ``2r + delta`` of its own (what a round's problem
refuses, :class:`planners.Problem`). An aircraft held ``max_holds`` times is *rejected*: it is never
allocated, and the stream says so.

Each step is a function from plain data to plain data: :func:`first_state` and :func:`next_round`
(the waiting line and the round's :class:`RoundPlan`), then the mechanism
(:mod:`planners.streams.mechanism`) and :func:`advance` (the commitments after the round).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from planners.errors import ValidationError, finite_number
from planners.problem import MovingObstacle, Problem
from planners.streams.data import Stream

_TIME_TOL = 1e-9  # s: an arrival this close to a round's time is in time for it


@dataclass(frozen=True)
class RoundRule:
    """When rounds happen and how many aircraft each takes (module docstring).

    Exactly one of ``period`` (s, a positive multiple of ``dt``) and ``every`` (arrivals, >= 1).
    ``max_agents``: at most this many aircraft per round (``None``: all waiting). ``retry`` (s):
    with ``every``, the time between rounds once no arrival is left. ``hold_clearance`` (m, ``None``:
    ``2 (2r + delta)``) and ``hold_window`` (s): the start clearance a round needs from every
    committed aircraft. ``max_holds``: holds before an aircraft is rejected.
    """

    period: float | None = None
    every: int | None = None
    max_agents: int | None = None
    retry: float = 1.0
    hold_clearance: float | None = None
    hold_window: float = 1.0
    max_holds: int = 20

    def __post_init__(self) -> None:
        if (self.period is None) == (self.every is None):
            raise ValidationError("period", "give exactly one of period (s) and every (arrivals)")
        if self.period is not None:
            object.__setattr__(self, "period", finite_number(self.period, "period", minimum=0.0, strict=True))
        for name, least, optional in (("every", 1, True), ("max_agents", 1, True), ("max_holds", 0, False)):
            value = getattr(self, name)
            if value is None and optional:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
                raise ValidationError(name, f"must be an integer >= {least}, got {value!r}")
            object.__setattr__(self, name, int(value))
        object.__setattr__(self, "retry", finite_number(self.retry, "retry", minimum=0.0, strict=True))
        object.__setattr__(self, "hold_window", finite_number(self.hold_window, "hold_window", minimum=0.0))
        if self.hold_clearance is not None:
            clearance = finite_number(self.hold_clearance, "hold_clearance", minimum=0.0)
            object.__setattr__(self, "hold_clearance", clearance)

    def steps(self, value: float, name: str, dt: float) -> int:
        """``value`` seconds as a whole number of steps (a ValidationError naming ``name`` if it is not one)."""
        steps = round(value / dt)
        if steps < 1 or abs(steps * dt - value) > 1e-9 * max(1.0, value):
            raise ValidationError(name, f"{value:g} s is not a positive multiple of dt = {dt:g} s")
        return steps

    def to_dict(self) -> dict:
        return {
            "period": self.period, "every": self.every, "max_agents": self.max_agents, "retry": self.retry,
            "hold_clearance": self.hold_clearance, "hold_window": self.hold_window, "max_holds": self.max_holds,
        }  # fmt: skip


@dataclass(frozen=True, eq=False)
class Flight:
    """A committed aircraft: its executed ``states (L+1, 4)`` and ``controls (L, 2)`` from its entry
    step ``entry`` (global) to its landing step ``entry + L``; it is in the airspace in between."""

    aircraft: int
    round: int
    entry: int
    states: np.ndarray
    controls: np.ndarray

    @property
    def landing(self) -> int:
        """The global landing step (it leaves the airspace after it)."""
        return self.entry + self.states.shape[0] - 1

    def window(self, start: int, horizon: int) -> MovingObstacle | None:
        """The flight in the local time of a round at global step ``start`` (steps ``0..S``,
        ``S = min(landing - start, horizon)``), or None when it is not in the airspace for one interval."""
        last = min(self.landing - start, horizon)
        if start < self.entry or last < 1:
            return None
        offset = start - self.entry
        return MovingObstacle(self.states[offset : offset + last + 1], label=f"aircraft {self.aircraft}")


@dataclass(frozen=True)
class Waiting:
    """An aircraft that arrived and is not allocated yet: since which round step it waits, how often it was held."""

    aircraft: int
    since: int
    holds: int = 0


@dataclass(frozen=True, eq=False)
class StreamState:
    """Where a stream is between two rounds: the committed ``flights`` (by aircraft), the waiting
    line, the next arrival not yet in it, the last round's step and count, and the rejected aircraft."""

    flights: tuple[Flight, ...] = ()
    waiting: tuple[Waiting, ...] = ()
    next_arrival: int = 0
    last_step: int = -1
    rounds: int = 0
    rejected: tuple[tuple[int, str], ...] = ()

    def done(self, stream: Stream) -> bool:
        return self.next_arrival >= stream.n_aircraft and not self.waiting


@dataclass(frozen=True, eq=False)
class RoundPlan:
    """One round before its reports: its index and global step, the aircraft it allocates (in agent
    order), the committed aircraft it keeps clear of (in moving-obstacle order), the problem, and
    the aircraft it holds (with why) and rejects."""

    index: int
    step: int
    aircraft: tuple[int, ...]
    committed: tuple[int, ...]
    problem: Problem | None
    held: tuple[tuple[int, str], ...]
    rejected: tuple[tuple[int, str], ...]
    origin: StreamState  # the state the plan was made from
    state: StreamState  # that state with its waiting line updated

    def time(self, stream: Stream) -> float:
        return self.step * stream.dynamics.dt


def arrival_step(stream: Stream, aircraft: int) -> int:
    """The first grid step at or after aircraft ``aircraft``'s arrival."""
    return math.ceil(stream.arrivals[aircraft].time / stream.dynamics.dt - _TIME_TOL)


def first_state(stream: Stream, rule: RoundRule) -> StreamState:
    """The state before the first round (validates ``rule`` against the stream's ``dt``)."""
    dt = stream.dynamics.dt
    if rule.period is not None:
        rule.steps(rule.period, "period", dt)
    else:
        rule.steps(rule.retry, "retry", dt)
    return StreamState()


def _round_step(stream: Stream, rule: RoundRule, state: StreamState) -> int | None:
    """The global step of the next round (None: the stream is done)."""
    if state.done(stream):
        return None
    dt, n = stream.dynamics.dt, stream.n_aircraft
    earliest = state.last_step + 1
    if rule.period is not None:
        period = rule.steps(rule.period, "period", dt)
        if not state.waiting:  # skip empty rounds: the first round time at or after the next arrival
            earliest = max(earliest, arrival_step(stream, state.next_arrival))
        return math.ceil(earliest / period) * period
    if state.next_arrival >= n or len(state.waiting) >= rule.every:  # enough wait: a round every retry seconds
        return max(earliest, state.last_step + rule.steps(rule.retry, "retry", dt))
    k = min(state.next_arrival + rule.every - len(state.waiting), n) - 1  # the arrival that fills the round
    return max(earliest, arrival_step(stream, k))


def next_round(stream: Stream, rule: RoundRule, state: StreamState) -> RoundPlan | None:
    """The next round's plan (None when every aircraft is allocated or rejected)."""
    step = _round_step(stream, rule, state)
    if step is None:
        return None
    waiting, arrival = list(state.waiting), state.next_arrival
    while arrival < stream.n_aircraft and arrival_step(stream, arrival) <= step:
        waiting.append(Waiting(arrival, step))
        arrival += 1
    horizon = stream.horizon_steps()
    windows = [(f.aircraft, f.window(step, horizon)) for f in state.flights]
    windows = [(i, w) for i, w in windows if w is not None]
    committed, moving = tuple(i for i, _ in windows), tuple(w for _, w in windows)
    taken, held, rejected, keep = [], [], [], []
    for wait in sorted(waiting, key=lambda w: (stream.arrivals[w.aircraft].time, w.aircraft)):
        reason = "the round is full" if rule.max_agents is not None and len(taken) >= rule.max_agents else ""
        if not reason:
            reason = _blocked(stream, rule, wait.aircraft, taken, moving, step, horizon)
        if not reason:
            taken.append(wait.aircraft)
            continue
        held.append((wait.aircraft, reason))
        if wait.holds + 1 >= rule.max_holds:
            rejected.append((wait.aircraft, f"held {wait.holds + 1} times; last: {reason}"))
        else:
            keep.append(replace(wait, holds=wait.holds + 1))
    problem = None
    if taken:
        specs = [stream.agent(i) for i in taken]
        problem = stream.airspace(specs, moving, horizon, name=f"{stream.name}-round-{state.rounds}")
    new_state = replace(state, waiting=tuple(keep), next_arrival=arrival, rejected=state.rejected + tuple(rejected))
    return RoundPlan(
        state.rounds, step, tuple(taken), committed, problem, tuple(held), tuple(rejected), state, new_state
    )


def _blocked(stream: Stream, rule: RoundRule, aircraft: int, taken, moving, step: int, horizon: int) -> str:
    """Why ``aircraft`` cannot start in this round (module docstring, *Holds*), or ""."""
    arrival, spec = stream.arrivals[aircraft], stream.agent(aircraft)
    clearance = rule.hold_clearance
    if clearance is None:
        clearance = 2 * (2 * stream.radius + stream.separation_margin)  # twice Stage 1's 2r + delta
    window = int(rule.hold_window / stream.dynamics.dt + 1e-9) + 1
    for obstacle in moving:
        near = np.linalg.norm(obstacle.states[:window, :2] - arrival.x0[:2], axis=-1).min()
        if near < clearance:
            return f"{obstacle.label} passes {near:.3g} m from its start (< {clearance:.3g} m)"
    try:
        stream.airspace([spec], moving, horizon)
    except ValidationError as exc:
        return exc.reason
    try:
        others = [stream.agent(i) for i in taken]
        stream.airspace([*others, spec], horizon_steps=horizon)
    except ValidationError as exc:  # agents[j].x0 or .goal, j < len(taken): an aircraft taken before
        index = exc.field[len("agents[") :].split("]")[0]
        who = f"aircraft {taken[int(index)]}" if index.isdigit() and int(index) < len(taken) else "the round"
        return f"beside {who}: {exc.reason}"
    return ""


def advance(plan: RoundPlan, flights: tuple[Flight, ...]) -> StreamState:
    """The state after ``plan``'s round, which committed ``flights`` (none when it failed)."""
    origin = plan.origin
    return replace(plan.state, flights=origin.flights + tuple(flights), last_step=plan.step, rounds=origin.rounds + 1)
