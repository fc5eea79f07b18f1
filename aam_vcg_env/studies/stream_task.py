"""One run of a whole stream as a study task (:class:`StreamTask`), and the numbers a study keeps of it.

The task holds the stream's spec (a family name with its arguments, or a file's whole stream), the
variant, the round rule and every aircraft's report; its key is the SHA-256 of that, so a store
holds each stream run once and an interrupted study resumes (:mod:`aam_vcg_env.studies.stream`).
"""

from __future__ import annotations

import hashlib
import math
import os
import socket
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

import planners
from aam_vcg_env.studies.tasks import ERROR_STATUS, canonical_json, normalize_options
from planners import scenarios
from planners.options import check_variant
from planners.streams import RoundRule, Stream, run_stream, stream_to_dict

NUMBERS = ("true_cost", "reported_cost", "pivot_cost", "transfer", "utility")


def stream_spec(name: str, **options) -> dict[str, Any]:
    """A stream as a task holds it: a family name with its arguments, or a file's whole stream."""
    if str(name) in scenarios.STREAMS:
        scenarios.get_stream(name, **options)  # validate now (errors name the option)
        return {"name": str(name), **{k: v for k, v in sorted(options.items()) if v is not None}}
    stream = scenarios.get_stream(name)
    return {"name": stream.name, "stream": stream_to_dict(stream)}


def build_stream(spec: Mapping[str, Any]) -> Stream:
    if "stream" in spec:
        return planners.streams.stream_from_dict(spec["stream"])
    return scenarios.get_stream(spec["name"], **{k: v for k, v in spec.items() if k != "name"})


def stream_numbers(outcome: planners.streams.StreamOutcome) -> dict[str, Any]:
    """The numbers of a stream a study keeps: per aircraft, per round (with the round's problem), the stream's."""
    rounds = []
    for r in outcome.rounds:
        o = r.outcome
        rounds.append(
            {
                "index": r.plan.index,
                "time": r.plan.time(outcome.stream),
                "aircraft": list(r.plan.aircraft),
                "committed": list(r.plan.committed),
                "held": [a for a, _ in r.plan.held],
                "status": r.status.value,
                "social_cost": None if o is None else float(np.sum(o.true_cost)),
                "seconds": None if o is None else float(o.timings.get("total_s", math.nan)),
                "problem": None if r.plan.problem is None else planners.problem_to_dict(r.plan.problem),
            }
        )
    return {
        "status": outcome.status.value,
        "message": outcome.message,
        "social_cost": outcome.social_cost,
        "complete": outcome.complete,
        "safe": bool(outcome.safety.safe),
        "min_separation_continuous": float(outcome.safety.min_separation_continuous),
        "round_of": [int(v) for v in outcome.round_of],
        **{name: [float(v) for v in outcome.per_aircraft(name)] for name in NUMBERS},
        "rounds": rounds,
    }


def execute_stream_task(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Run one :class:`StreamTask` payload: the stream's numbers plus ``elapsed_s`` and ``worker``."""
    start = time.perf_counter()
    try:
        task = StreamTask.from_dict(payload)
        result = stream_numbers(task.run())
    except Exception as exc:  # noqa: BLE001 - a task must report, never kill the study
        result = {"status": ERROR_STATUS, "message": f"{type(exc).__name__}: {exc}", "rounds": []}
    result["elapsed_s"] = time.perf_counter() - start
    result["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return result


@dataclass(frozen=True)
class StreamTask:
    """One run of a whole stream: ``(stream spec, variant, round rule, every aircraft's report, options)``."""

    stream: dict = field(hash=False)
    variant: str
    rule: dict = field(hash=False)
    reports: tuple = field(hash=False)
    options: dict = field(default_factory=dict, hash=False)
    worker: ClassVar = staticmethod(execute_stream_task)

    @classmethod
    def make(cls, stream: Mapping, variant: str, rule: Mapping, reports: Sequence[float], options=None) -> StreamTask:
        check_variant(variant)
        RoundRule(**rule)
        return cls(dict(stream), str(variant), dict(rule), tuple(float(v) for v in reports), normalize_options(options))

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "stream", "stream": self.stream, "variant": self.variant, "rule": self.rule,
            "reports": list(self.reports), "options": dict(self.options),
        }  # fmt: skip

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StreamTask:
        return cls.make(data["stream"], data["variant"], data["rule"], data["reports"], data.get("options"))

    @property
    def key(self) -> str:
        return hashlib.sha256(canonical_json(self.to_dict()).encode()).hexdigest()

    def run(self) -> planners.streams.StreamOutcome:
        rule = RoundRule(**self.rule)
        return run_stream(build_stream(self.stream), self.variant, list(self.reports), rule, **self.options)
