"""A stream outcome as JSON (``"schema": "aam-vcg/stream/1"``) and its identities, checkable from the file.

The file holds the stream (:func:`planners.streams.stream_to_dict`), the variant, the round rule, the
reports, every round (its time, aircraft, committed aircraft, holds and its batch outcome JSON,
:data:`planners.SCHEMA`), every aircraft's numbers and flight window, the stream's check and status.
:func:`check_stream_identities` verifies, from the file alone:

- every round's outcome passes :func:`planners.check_outcome_identities`;
- each aircraft's numbers are its round's (agent ``a`` of round ``r`` is ``rounds[r].aircraft[a]``);
- each committed aircraft, as a moving obstacle of a later round, is its own round's executed
  trajectory from that round's step on, exactly (the commitments are never changed);
- ``social_cost`` is the sum of the allocated aircraft's true costs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planners.outcome import check_outcome_identities, software_versions
from planners.serialization import json_ready
from planners.streams.data import stream_to_dict
from planners.streams.mechanism import StreamOutcome

STREAM_SCHEMA = "aam-vcg/stream/1"
#: the per-aircraft numbers of the file (each its round's)
AIRCRAFT_NUMBERS = ("true_cost", "reported_cost", "pivot_cost", "transfer", "utility")


def stream_outcome_to_dict(outcome: StreamOutcome, include_timings: bool = True) -> dict[str, Any]:
    """The stream outcome JSON (module docstring; NaN and inf become ``null``)."""
    rounds = []
    for r in outcome.rounds:
        plan = r.plan
        rounds.append(
            {
                "index": plan.index,
                "time": plan.time(outcome.stream),
                "step": plan.step,
                "aircraft": list(plan.aircraft),
                "committed": list(plan.committed),
                "held": [[a, why] for a, why in plan.held],
                "rejected": [[a, why] for a, why in plan.rejected],
                "status": r.status.value,
                "outcome": None if r.outcome is None else r.outcome.to_dict(include_timings),
            }
        )
    round_of = outcome.round_of
    numbers = {name: outcome.per_aircraft(name) for name in AIRCRAFT_NUMBERS}
    aircraft = []
    for i, flight in enumerate(outcome.flights):
        entry = (
            None
            if flight is None
            else {"round": flight.round, "entry_step": flight.entry, "landing_step": flight.landing}
        )
        aircraft.append({"round": int(round_of[i]), "flight": entry, **{k: numbers[k][i] for k in AIRCRAFT_NUMBERS}})
    scalar = bool(np.all(outcome.reports[:, 0] == outcome.reports[:, 1]))
    return json_ready(
        {
            "schema": STREAM_SCHEMA,
            "stream": stream_to_dict(outcome.stream),
            "variant": outcome.variant,
            "rule": outcome.rule.to_dict(),
            "reports": outcome.reports[:, 0].tolist() if scalar else outcome.reports.tolist(),
            "rounds": rounds,
            "aircraft": aircraft,
            "social_cost": outcome.social_cost,
            "complete": outcome.complete,
            "rejected": [[a, why] for a, why in outcome.rejected],
            "status": outcome.status.value,
            "message": outcome.message,
            "safety": outcome.safety.to_dict(),
            "timings": dict(outcome.timings) if include_timings else {},
            "versions": software_versions(),
        }
    )


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def check_stream_identities(data: dict[str, Any], rtol: float = 1e-9) -> list[str]:
    """The identities of a stream outcome JSON dict (module docstring); an empty list: consistent."""
    problems: list[str] = []
    if data.get("schema") != STREAM_SCHEMA:
        problems.append(f"schema is {data.get('schema')!r}, expected {STREAM_SCHEMA!r}")
    executed: dict[int, tuple[int, np.ndarray]] = {}  # aircraft -> (its round's step, executed states)
    for r in data["rounds"]:
        outcome = r["outcome"]
        if outcome is None:
            continue
        problems += [f"round {r['index']}: {p}" for p in check_outcome_identities(outcome, rtol)]
        states = np.array(outcome["executed"]["states"], dtype=float)
        for a, aircraft in enumerate(r["aircraft"]):
            row = data["aircraft"][aircraft]
            if row["flight"] is not None:
                executed[aircraft] = (r["step"], states[a])
            for name in ("true_cost", "transfer", "utility"):
                if row["flight"] is not None and not _same(row[name], outcome["agents"][a][name], rtol):
                    problems.append(
                        f"aircraft {aircraft}.{name} {row[name]} != round {r['index']}'s {outcome['agents'][a][name]}"
                    )
        moving = outcome["scenario"].get("moving_obstacles", [])
        if len(moving) != len(r["committed"]):
            problems.append(f"round {r['index']}: {len(moving)} moving obstacles for {len(r['committed'])} committed")
            continue
        for obstacle, aircraft in zip(moving, r["committed"], strict=True):
            if aircraft not in executed:
                problems.append(f"round {r['index']}: committed aircraft {aircraft} has no earlier flight")
                continue
            start, states = executed[aircraft]
            window = np.array(obstacle["states"], dtype=float)
            offset = r["step"] - start
            if not np.array_equal(window, states[offset : offset + len(window)]):
                problems.append(
                    f"round {r['index']}: aircraft {aircraft}'s commitment differs from its executed flight"
                )
    costs = [_number(row["true_cost"]) for row in data["aircraft"] if row["flight"] is not None]
    if not _same(data["social_cost"], float(np.sum(costs)), rtol):
        problems.append(f"social_cost {data['social_cost']} != {float(np.sum(costs))}")
    if data["status"] == "ok" and not data["safety"]["safe"]:
        problems.append("status ok but the stream check failed")
    return problems


def _same(a, b, rtol: float) -> bool:
    x, y = _number(a), _number(b)
    if np.isnan(x) and np.isnan(y):
        return True
    return abs(x - y) <= rtol * max(1.0, abs(x), abs(y))
