"""The stream mechanism: rounds of the batch mechanism, each over the aircraft it allocates, with
the earlier rounds' aircraft committed.

Round ``r`` (:mod:`planners.streams.rounds` says when it happens and who is in it) is one run of
:func:`planners.run` on the round's problem: its agents are the round's aircraft, its moving
obstacles the committed aircraft, so every stage (Stage 1, the corridors, the QPs, the execution
and the safety check) keeps clear of them with the margins it keeps between agents. Any variant
P1-P6 runs among the round's agents; its Clarke pivots are the round's leave-one-out problems,
which keep the same moving obstacles: the commitments are held fixed,

    t_i = sum_{j in r, j != i} J_j(y*, theta~_j) - sum_{j in r, j != i} J_j(y*_{-i}, theta~_j),

and ``u_i = -J_i(true) - t_i`` as in a batch. So within a round P6 keeps truth dominant given the
commitments. Across rounds a report also changes the trajectories that later aircraft must avoid:
an externality the round's transfers do not charge (measured by ``aam-vcg stream``).

After the round, each allocated aircraft is committed (a :class:`planners.streams.rounds.Flight`): its
executed states from the round's step to its landing step, never changed again. A round whose
status is not ``ok`` or ``pivot_failed`` allocates nobody: its aircraft are not committed and
the stream's status is the round's. The whole stream is then certified pair by pair
(:mod:`planners.streams.certify`); a stream that fails it is ``unsafe``, never ``ok``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from planners.cache import MechanismCache, default_cache
from planners.errors import ValidationError
from planners.mechanism.run import run
from planners.options import MechanismOptions, check_variant
from planners.outcome import Outcome
from planners.problem import as_report_multipliers
from planners.status import Status
from planners.streams.certify import StreamSafety, certify_flights
from planners.streams.data import Stream
from planners.streams.rounds import Flight, RoundPlan, RoundRule, StreamState, advance, first_state, next_round

#: round statuses whose allocation is executed and committed
COMMITTED_STATUSES = (Status.OK, Status.PIVOT_FAILED)


@dataclass(frozen=True, eq=False)
class RoundOutcome:
    """One round: its plan (when, who, which commitments, holds) and the batch outcome of its agents
    (agent ``a`` of the outcome is aircraft ``plan.aircraft[a]``); ``flights`` it committed."""

    plan: RoundPlan
    outcome: Outcome | None
    flights: tuple[Flight, ...]

    @property
    def status(self) -> Status:
        return self.outcome.status if self.outcome is not None else Status.OK


def check_reports(reports, n_aircraft: int) -> np.ndarray:
    """``(N, 2)`` report multipliers of every aircraft (``None``: everyone truthful)."""
    if reports is None:
        return np.ones((n_aircraft, 2))
    try:
        return as_report_multipliers(reports, n_aircraft)
    except ValidationError as exc:
        raise ValidationError("reports", exc.reason) from None


def commit(plan: RoundPlan, outcome: Outcome) -> tuple[Flight, ...]:
    """The round's executed trajectories from its step to each aircraft's landing step."""
    flights = []
    for a, aircraft in enumerate(plan.aircraft):
        landing = plan.problem.agents[a].landing_step
        states = np.array(outcome.states[a, : landing + 1])
        controls = np.array(outcome.controls[a, :landing])
        states.setflags(write=False)
        controls.setflags(write=False)
        flights.append(Flight(aircraft, plan.index, plan.step, states, controls))
    return tuple(flights)


def run_round(
    plan: RoundPlan, reports: np.ndarray, variant: str, options: MechanismOptions, cache: MechanismCache
) -> RoundOutcome:
    """The round of ``plan`` with the reports ``reports (N_stream, 2)`` of its aircraft."""
    if plan.problem is None:
        return RoundOutcome(plan, None, ())
    outcome = run(plan.problem, reports[list(plan.aircraft)], variant, cache=cache, **asdict(options))
    flights = commit(plan, outcome) if outcome.status in COMMITTED_STATUSES else ()
    return RoundOutcome(plan, outcome, flights)


@dataclass(frozen=True, eq=False)
class StreamOutcome:
    """A whole stream: its rounds, every aircraft's flight and numbers, the status and the check.

    Per aircraft ``i`` (NaN, or ``-1``, where it was not allocated): ``round_of``, ``true_cost``,
    ``reported_cost``, ``pivot_cost``, ``transfer``, ``utility`` (its round's numbers),
    ``flights[i]``. ``social_cost`` is ``sum_i J_i(true)`` over the allocated aircraft. ``status``:
    the first round status that is not ``ok``, else ``unsafe`` if the check fails, else ``ok``;
    ``rejected`` aircraft (held too often) and ``dropped`` ones (their round failed) are listed.
    """

    stream: Stream
    variant: str
    rule: RoundRule
    options: MechanismOptions
    reports: np.ndarray
    rounds: tuple[RoundOutcome, ...]
    flights: tuple[Flight | None, ...]
    status: Status
    message: str
    safety: StreamSafety
    rejected: tuple[tuple[int, str], ...]
    timings: dict

    @property
    def ok(self) -> bool:
        return self.status is Status.OK

    @property
    def n_aircraft(self) -> int:
        return self.stream.n_aircraft

    @property
    def round_of(self) -> np.ndarray:
        out = np.full(self.n_aircraft, -1)
        for r in self.rounds:
            out[list(r.plan.aircraft)] = r.plan.index
        return out

    def per_aircraft(self, name: str) -> np.ndarray:
        """The outcome array ``name`` (``true_cost``, ``transfer``, ...) by aircraft (NaN where not allocated)."""
        out = np.full(self.n_aircraft, np.nan)
        for r in self.rounds:
            if r.outcome is not None and r.flights:
                out[list(r.plan.aircraft)] = getattr(r.outcome, name)
        return out

    @property
    def true_cost(self) -> np.ndarray:
        return self.per_aircraft("true_cost")

    @property
    def transfer(self) -> np.ndarray:
        return self.per_aircraft("transfer")

    @property
    def utility(self) -> np.ndarray:
        return self.per_aircraft("utility")

    @property
    def social_cost(self) -> float:
        """``sum_i J_i(true)`` over the allocated aircraft."""
        return float(np.nansum(self.true_cost))

    @property
    def dropped(self) -> tuple[int, ...]:
        """Aircraft whose round failed (never committed)."""
        return tuple(a for r in self.rounds if r.outcome is not None and not r.flights for a in r.plan.aircraft)

    @property
    def complete(self) -> bool:
        """Every aircraft was allocated."""
        return all(f is not None for f in self.flights)

    def to_dict(self, include_timings: bool = True) -> dict:
        """The stream outcome JSON (:mod:`planners.streams.records`)."""
        from planners.streams.records import stream_outcome_to_dict

        return stream_outcome_to_dict(self, include_timings)

    def save_json(self, path, include_timings: bool = True):
        import json
        from pathlib import Path

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(include_timings), allow_nan=False))
        return path


def run_stream(
    stream: Stream,
    variant: str = "P4",
    reports=None,
    rule: RoundRule | None = None,
    *,
    cache: MechanismCache | None = None,
    prefix: tuple[RoundOutcome, ...] = (),
    **options,
) -> StreamOutcome:
    """Allocate ``stream`` in rounds (module docstring).

    Args:
        stream: the arrivals.
        variant: one of :data:`planners.VARIANTS`, run in every round.
        reports (array-like | None): every aircraft's report multiplier, ``(N,)`` or ``(N, 2)`` (``None``: truthful).
        rule: when rounds happen (default: every 4 s, at most 4 aircraft a round).
        cache: solver cache (a process-wide one if None).
        prefix: rounds already run (the first rounds of a run of this stream, with the same reports
            of their aircraft): they are kept, and the stream goes on after them.
        **options (Any): fields of :class:`planners.MechanismOptions`, the same in every round.
    """
    if not isinstance(stream, Stream):
        raise ValidationError("stream", f"expected a planners.streams.Stream, got {type(stream).__name__}")
    check_variant(variant)
    rule = rule if rule is not None else RoundRule(period=4.0, max_agents=4)
    opts = MechanismOptions.from_mapping(options)
    lam = check_reports(reports, stream.n_aircraft)
    started = time.perf_counter()
    state = advance(prefix[-1].plan, prefix[-1].flights) if prefix else first_state(stream, rule)
    cache = cache if cache is not None else default_cache()
    rounds = tuple(prefix) + stream_rounds(stream, variant, lam, rule, opts, cache, state)
    return finish(stream, variant, rule, opts, lam, rounds, time.perf_counter() - started)


def stream_rounds(
    stream: Stream,
    variant: str,
    reports: np.ndarray,
    rule: RoundRule,
    options: MechanismOptions,
    cache: MechanismCache,
    state: StreamState,
) -> tuple[RoundOutcome, ...]:
    """Every round from ``state`` to the end of the stream."""
    rounds = []
    while (plan := next_round(stream, rule, state)) is not None:
        outcome = run_round(plan, reports, variant, options, cache)
        rounds.append(outcome)
        state = advance(plan, outcome.flights)
    return tuple(rounds)


def finish(
    stream: Stream,
    variant: str,
    rule: RoundRule,
    options: MechanismOptions,
    reports: np.ndarray,
    rounds: tuple[RoundOutcome, ...],
    seconds: float,
) -> StreamOutcome:
    """The stream's outcome from its rounds: flights, the check, the status."""
    flights: list[Flight | None] = [None] * stream.n_aircraft
    for r in rounds:
        for flight in r.flights:
            flights[flight.aircraft] = flight
    flown = [f for f in flights if f is not None]
    safety = certify_flights(flown, stream.dynamics, stream.radius, stream.obstacles)
    rejected = tuple(item for r in rounds for item in r.plan.rejected)
    failed = [r for r in rounds if r.status is not Status.OK]
    messages = [f"round {r.plan.index}: {r.status.value} ({r.outcome.message})" for r in failed]
    status = failed[0].status if failed else Status.OK
    if not safety.safe:
        messages.append("stream check: " + "; ".join(safety.violations))
        status = Status.UNSAFE if status in COMMITTED_STATUSES else status
    if rejected:
        messages.append(f"{len(rejected)} aircraft rejected: " + "; ".join(f"{a}: {why}" for a, why in rejected))
    round_seconds = [r.outcome.timings.get("total_s", 0.0) if r.outcome is not None else 0.0 for r in rounds]
    timings = {
        "total_s": seconds,
        "rounds_s": float(np.sum(round_seconds)),
        "max_round_s": max(round_seconds, default=0),
    }
    return StreamOutcome(
        stream, variant, rule, options, reports, tuple(rounds), tuple(flights), status, "; ".join(messages), safety,
        rejected, timings,
    )  # fmt: skip
