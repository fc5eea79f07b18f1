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
#: floor (1e-8) and P6's landing; P6 again by its pivots' skipped re-solve (2026-12-16)
NOMINAL_DIGESTS = {
    "P1": "3b7aeebb82e8b81a415397cc3b52493ba2136d9575781662f0113d0e2f90e4d6",
    "P2": "efd641700ea42bd1f774088a85a2972bc140accff092ea0761e5f40bab89926f",
    "P3": "cd8b23a390d78e63128c08a0f54eea48591adfcb6669cb9ddc50429f50748781",
    "P4": "a0546c27af7d97db22b8b2f27d5d87844eff89937aed50f4cd50f26e3f56c89c",
    "P5": "718fa066233c9c5b3de9ee30c1df1102f85e001a526652064b9f261aa86e2355",
    "P6": "3f0fd39ed05688b8039c774ec70216cbc92cda74dcd606761bacd554126022da",
}


def outcome_digest(outcome) -> str:
    data = outcome.to_dict(include_timings=False)
    text = json.dumps({k: data[k] for k in KEYS if k in data}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("variant", sorted(NOMINAL_DIGESTS))
def test_nominal_outcome_json_is_bit_identical(nominal_run, variant):
    assert outcome_digest(nominal_run(variant)) == NOMINAL_DIGESTS[variant]
