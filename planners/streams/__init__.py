"""Streams: aircraft that keep arriving, allocated in receding-horizon rounds.

A :class:`Stream` is a list of :class:`Arrival` s through one airspace; :func:`run_stream` allocates
it in rounds (:class:`RoundRule`), each a run of the batch mechanism among the aircraft that arrived
since the last round, with the aircraft of earlier rounds committed as moving obstacles
(:class:`planners.MovingObstacle`); :func:`certify_flights` checks the whole stream pair by pair.
Stream files and the ``paper-stream`` family are in :mod:`planners.scenarios.stream`.
"""

from planners.streams.certify import StreamSafety, certify_flights
from planners.streams.data import Arrival, Stream, stream_from_dict, stream_to_dict
from planners.streams.mechanism import RoundOutcome, StreamOutcome, run_round, run_stream
from planners.streams.records import STREAM_SCHEMA, check_stream_identities, stream_outcome_to_dict
from planners.streams.rounds import Flight, RoundPlan, RoundRule, StreamState, advance, first_state, next_round

__all__ = [
    "STREAM_SCHEMA",
    "check_stream_identities",
    "stream_outcome_to_dict",
    "Arrival",
    "Flight",
    "RoundOutcome",
    "RoundPlan",
    "RoundRule",
    "Stream",
    "StreamOutcome",
    "StreamSafety",
    "StreamState",
    "advance",
    "certify_flights",
    "first_state",
    "next_round",
    "run_round",
    "run_stream",
    "stream_from_dict",
    "stream_to_dict",
]
