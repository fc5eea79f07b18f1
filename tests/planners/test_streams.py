"""Streams: rounds of the mechanism with the earlier rounds' aircraft committed.

On ``compact-stream`` (8 aircraft, seed 0, a round every second, at most 4 aircraft a round): every
round's outcome passes the outcome identities, the whole stream passes an exact continuous-time
separation check written here, the commitments are bit for bit the executed flights and do not move
when a later report changes, one seed gives one stream, and under P6 no tested misreport pays
within its round. Compared within runs, never with stored numbers.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from separation_check import exact_distance

import planners
from planners import scenarios
from planners.cache import default_cache
from planners.streams import (
    Arrival,
    RoundRule,
    Stream,
    certify_flights,
    check_stream_identities,
    run_round,
    run_stream,
    stream_from_dict,
    stream_to_dict,
)
from planners.streams.mechanism import finish

RULE = RoundRule(period=1.0, max_agents=4)


@pytest.fixture(scope="module")
def stream() -> Stream:
    return scenarios.get_stream("compact-stream", n_aircraft=8, seed=0)


@pytest.fixture(scope="module")
def p4(stream):
    return run_stream(stream, "P4", rule=RULE)


@pytest.fixture(scope="module")
def p6(stream):
    return run_stream(stream, "P6", rule=RULE)


def test_a_stream_of_eight_in_three_rounds_or_more_passes_every_identity(p4):
    assert p4.ok, p4.message
    assert p4.complete and len(p4.rounds) >= 3
    assert sum(len(r.plan.aircraft) for r in p4.rounds) == 8
    assert any(r.plan.committed for r in p4.rounds)  # commitments really constrain a round
    for r in p4.rounds:
        assert not planners.check_outcome_identities(r.outcome.to_dict())
        assert len(r.outcome.problem.moving_obstacles) == len(r.plan.committed)
    data = json.loads(json.dumps(p4.to_dict()))
    assert not check_stream_identities(data)


def test_the_whole_stream_is_separated_in_continuous_time(stream, p4):
    """Every pair of aircraft in the air together, from one round or two, keeps ``2r`` at every instant
    (the exact check of ``separation_check``), and every aircraft ``r`` from the walls at the samples;
    the stream's own check agrees."""
    dt, r = stream.dynamics.dt, stream.radius
    flights = [f for f in p4.flights if f is not None]
    closest, across = np.inf, 0
    for a, fa in enumerate(flights):
        for fb in flights[a + 1 :]:
            start, end = max(fa.entry, fb.entry), min(fa.landing, fb.landing)
            if end <= start:
                continue
            across += fa.round != fb.round
            pa, pb = (f.states[start - f.entry : end - f.entry + 1] for f in (fa, fb))
            closest = min(closest, exact_distance(pa, pb, dt))
        for wall in stream.obstacles:
            assert np.linalg.norm(fa.states[:, :2] - wall.center, axis=1).min() - wall.radius >= r - 1e-6
    assert across >= 2  # pairs from different rounds were checked
    assert closest >= 2 * r - 1e-6
    assert p4.safety.safe and p4.safety.min_separation_continuous == pytest.approx(closest, abs=1e-7)


def test_commitments_are_the_executed_flights_bit_for_bit(stream, p4):
    """Each flight is its round's executed trajectory to its landing step, and each later round's moving
    obstacle is exactly that flight from the later round's step on."""
    flights = {f.aircraft: f for f in p4.flights}
    for r in p4.rounds:
        for a, aircraft in enumerate(r.plan.aircraft):
            landing = r.outcome.problem.agents[a].landing_step
            assert np.array_equal(flights[aircraft].states, r.outcome.states[a, : landing + 1])
        for obstacle, aircraft in zip(r.outcome.problem.moving_obstacles, r.plan.committed, strict=True):
            flight = flights[aircraft]
            offset = r.plan.step - flight.entry
            assert np.array_equal(obstacle.states, flight.states[offset : offset + len(obstacle.states)])


def test_a_later_report_leaves_the_committed_flights_unchanged(stream, p4):
    """The last round's aircraft report x10: every flight of the earlier rounds is the same, bit for bit,
    and the last round's differ."""
    last = p4.rounds[-1].plan.aircraft
    reports = np.ones(stream.n_aircraft)
    reports[list(last)] = 10.0
    again = run_stream(stream, "P4", reports, rule=RULE)
    assert again.ok
    for before, after in zip(p4.flights, again.flights, strict=True):
        if before.aircraft in last:
            assert not np.array_equal(before.states, after.states)
        else:
            assert np.array_equal(before.states, after.states) and before.entry == after.entry


def test_one_seed_gives_one_stream():
    one = stream_to_dict(scenarios.get_stream("compact-stream", n_aircraft=8, seed=3))
    assert one == stream_to_dict(scenarios.get_stream("compact-stream", n_aircraft=8, seed=3))
    assert one != stream_to_dict(scenarios.get_stream("compact-stream", n_aircraft=8, seed=4))
    paper = scenarios.get_stream("paper-stream", rate=0.5, duration=60.0, seed=1)
    assert stream_to_dict(paper) == stream_to_dict(
        scenarios.get_stream("paper-stream", rate=0.5, duration=60.0, seed=1)
    )
    assert all(a.time < 60.0 for a in paper.arrivals) and paper.n_aircraft >= 10


@pytest.mark.parametrize("lie", [0.2, 5.0])
def test_under_p6_no_misreport_pays_within_its_round(p6, lie):
    """Each aircraft of every round misreports, the others truthful and the commitments fixed: its
    utility is never above the truthful one by more than ``1e-6 |u|``."""
    assert p6.ok, p6.message
    n = p6.n_aircraft
    options = p6.options
    for r in p6.rounds:
        for a, aircraft in enumerate(r.plan.aircraft):
            reports = np.ones((n, 2))
            reports[aircraft] = lie
            lied = run_round(r.plan, reports, "P6", options, default_cache())
            assert lied.outcome.ok
            truthful = r.outcome.utility[a]
            assert lied.outcome.utility[a] - truthful <= 1e-6 * abs(truthful)


def test_every_k_arrivals_makes_rounds_of_k(stream):
    """A round when the waiting line (new arrivals and held aircraft) reaches 3, at the grid step of the
    arrival that fills it; every aircraft is allocated once."""
    out = run_stream(stream, "P3", rule=RoundRule(every=3))
    assert out.ok and out.complete, out.message
    assert sorted(a for r in out.rounds for a in r.plan.aircraft) == list(range(stream.n_aircraft))
    for r in out.rounds:
        waiting = set(r.plan.aircraft) | {a for a, _ in r.plan.held}
        assert len(waiting) == 3 or r is out.rounds[-1]
        last = max(stream.arrivals[i].time for i in waiting)
        assert r.plan.step == int(np.ceil(last / stream.dynamics.dt - 1e-9))


def test_a_blocked_start_is_held_to_a_later_round(stream):
    """Two aircraft arriving together 0.5 m apart: the later one waits a round (and lands later by the wait)."""
    first = stream.arrivals[0]
    second = dataclasses.replace(first, time=first.time + 0.05, landing_time=first.landing_time + 0.05)
    second = Arrival(
        time=second.time, x0=first.x0 + [0.0, 0.5, 0.0, 0.0], goal=first.goal + [0.0, 1.0, 0.0, 0.0],
        landing_time=second.landing_time, Q=first.Q, Qf=first.Qf, R=first.R,
    )  # fmt: skip
    pair = dataclasses.replace(stream, arrivals=(first, second))
    out = run_stream(pair, "P4", rule=RULE)
    assert out.ok and out.complete, out.message
    assert out.round_of[1] > out.round_of[0]
    assert out.rounds[0].plan.held and out.rounds[0].plan.held[0][0] == 1
    assert out.flights[1].entry > out.flights[0].entry
    assert out.flights[1].landing - out.flights[1].entry == second.flight_steps(pair.dynamics.dt)


def test_an_unsafe_stream_is_never_reported_ok(stream, p4):
    """A flight moved onto another one's path: the stream check fails and the status is ``unsafe``."""
    rounds = list(p4.rounds)
    a, b = next(
        (x, y)
        for x in p4.flights
        for y in p4.flights
        if x.round != y.round and y.entry <= x.landing and x.entry < y.entry
    )
    k = [i for i, r in enumerate(rounds) if r.plan.index == b.round][0]
    offset = b.entry - a.entry
    moved = dataclasses.replace(b, states=a.states[offset : offset + len(b.states)].copy())
    if len(moved.states) < len(b.states):
        moved = dataclasses.replace(
            b, states=np.vstack([moved.states, np.repeat(moved.states[-1:], len(b.states) - len(moved.states), 0)])
        )
    rounds[k] = dataclasses.replace(rounds[k], flights=tuple(moved if f is b else f for f in rounds[k].flights))
    out = finish(stream, "P4", RULE, p4.options, p4.reports, tuple(rounds), 0.0)
    assert not out.safety.safe and out.status is planners.Status.UNSAFE and not out.ok
    assert certify_flights([a, moved], stream.dynamics, stream.radius).min_separation_continuous < 2 * stream.radius


def test_stream_files_round_trip_and_name_bad_fields(stream, tmp_path):
    for name in ("s.json", "s.yaml"):
        path = scenarios.save_stream(stream, tmp_path / name)
        assert stream_to_dict(scenarios.load_stream(path)) == stream_to_dict(stream)
    data = stream_to_dict(stream)

    def error(change) -> planners.ValidationError:
        bad = json.loads(json.dumps(data))
        change(bad)
        with pytest.raises(planners.ValidationError) as excinfo:
            stream_from_dict(bad)
        return excinfo.value

    e = error(lambda d: d["arrivals"][0].update(landing=1.0))
    assert e.field == "arrivals[0].landing" and "landing_time" in e.reason
    e = error(lambda d: d["arrivals"][1].update(time=-1.0))
    assert e.field == "arrivals[1].time"
    e = error(lambda d: d["arrivals"][2].update(time=d["arrivals"][1]["time"] - 0.5))
    assert e.field == "arrivals[2].time" and "order" in e.reason
    e = error(lambda d: d["arrivals"][0].update(landing_time=d["arrivals"][0]["time"]))
    assert e.field == "arrivals[0].landing_time"
    e = error(lambda d: d["arrivals"][0].update(landing_time=d["arrivals"][0]["time"] + 0.2))
    assert e.field == "arrivals[0].landing_time" and "v_max" in e.reason
    e = error(lambda d: d["arrivals"][0].update(goal=[0.0, 2.5, 0.0, 0.0]))
    assert e.field == "arrivals[0].goal" and "obstacles[0]" in e.reason
    e = error(lambda d: d.update(vmax=3.0))
    assert e.field == "vmax" and "v_max" in e.reason


def test_round_rules_are_validated():
    for kwargs, field in (
        ({}, "period"), ({"period": 1.0, "every": 2}, "period"), ({"every": 0}, "every"),
        ({"period": 1.0, "max_agents": 0}, "max_agents"), ({"period": -1.0}, "period"),
    ):  # fmt: skip
        with pytest.raises(planners.ValidationError) as excinfo:
            RoundRule(**kwargs)
        assert excinfo.value.field == field
    stream = scenarios.get_stream("compact-stream", n_aircraft=2, seed=0)
    with pytest.raises(planners.ValidationError) as excinfo:
        run_stream(stream, "P4", rule=RoundRule(period=0.25 + 1e-3))
    assert excinfo.value.field == "period"
