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
#: and again (not P2, P3) by 20 preconditioner iterations in the corridor and joint QPs
NOMINAL_DIGESTS = {
    "P1": "62164a75f6526cb4dd4594472da2d4c4fa9b3874f73c8563ed79d6812e7ddfaf",
    "P2": "efd641700ea42bd1f774088a85a2972bc140accff092ea0761e5f40bab89926f",
    "P3": "597ce34742ea8478d04cde43d721707bc0a627e070d871453965baabb2cdf59b",
    "P4": "ac7311260e218a5672153cd8150303b44ae26dc1bf8c756743ca5c17e6f09e44",
    "P5": "506ca3ecb608c2dc15338be035eda514aeb786b9719ffae8666d5f2529625c07",
    "P6": "69f5a27b6a80dfa866b952164c7ac3ad2695595d3b5586ac43af4cd6f3dde7a8",
}


def outcome_digest(outcome) -> str:
    data = outcome.to_dict(include_timings=False)
    text = json.dumps({k: data[k] for k in KEYS if k in data}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("variant", sorted(NOMINAL_DIGESTS))
def test_nominal_outcome_json_is_bit_identical(nominal_run, variant):
    assert outcome_digest(nominal_run(variant)) == NOMINAL_DIGESTS[variant]
