"""The nominal outcome JSON of every variant, pinned by its SHA-256 (restructurings keep it bit-identical).

The digest is over the outcome JSON's keys of :data:`KEYS` (``json.dumps(..., sort_keys=True)``):
every number of it (the scenario, the per-agent costs, transfers and utilities, the executed
trajectories, the mixing, the margins) to the last bit; a key added to the JSON later does not change
it. A change that is meant to move the numbers (a solver setting, a new default) updates the digests
here, and says so.
"""

from __future__ import annotations

import hashlib
import json

import pytest

#: the outcome JSON keys the digest covers (every number of DESIGN section 5; timings are not numbers of the run)
KEYS = (
    "scenario",
    "variant",
    "multipliers",
    "agents",
    "executed",
    "mixing",
    "social_valuation",
    "min_separation",
    "min_obstacle_clearance",
    "min_separation_continuous",
    "min_obstacle_clearance_continuous",
    "safe",
    "central_calls",
    "status",
)
#: computed on this machine's build (numpy, CasADi 3.8.2 with IPOPT/MUMPS, PIQP 0.6.4); every variant moved
#: on purpose by issue 11's Stage 1 (screened SCP through PIQP's own API, extrapolated directions, the KKT
#: stopping rule: the nominal Stage 1 ends 1.1e-7 from the old fixed point, the transfers within 6.5e-6
#: of the reported social cost, docs/performance.md), P5 and P6 also by the joint QP's regularization
#: floor (1e-8) and P6's landing; P6 again by its pivots' skipped re-solve (2026-12-16); P1 and P3-P6 by the
#: final re-solve and execution taking the fixed split as a parameter (not a variable held by equal bounds),
#: and again (not P2, P3) by 20 preconditioner iterations in the corridor and joint QPs; every variant by
#: issue 13's inter-sample safety default
NOMINAL_DIGESTS = {
    "P1": "dfd95f425e2549441a09c349a5230247086a05ae1f3fd9ced26ba800df1ad2d3",
    "P2": "89aa4040639d563199dd911a6c7bcf11ecb8dabe9b7f620e9e3a4403b02d69a7",
    "P3": "e2536887e6d5b84f6b0bd32a65c0f222ea0635f12aacc133f2387ba4de4c0ae1",
    "P4": "a5daf18076e2e850abf48e455d2b238af7c90ba3442f3a8b47cc2289d9a853e6",
    "P5": "55bff17254e7bf8cb426f9c6c25e7ca06eee507cf2e4ff039519bfbb36a51904",
    "P6": "62d6df63d9a0617e7f9f0030249b9c281e3772dfc2f1732ad80e2d03ac2d7222",
}


def outcome_digest(outcome) -> str:
    data = outcome.to_dict(include_timings=False)
    text = json.dumps({k: data[k] for k in KEYS if k in data}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("variant", sorted(NOMINAL_DIGESTS))
def test_nominal_outcome_json_is_bit_identical(nominal_run, variant):
    assert outcome_digest(nominal_run(variant)) == NOMINAL_DIGESTS[variant]
