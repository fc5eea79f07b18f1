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
#: floor (1e-8) and P6's landing, and by issue 13's inter-sample safety default
NOMINAL_DIGESTS = {
    "P1": "7ffdec6af0868f8341e9f830733f998e62f0f0866ac7a8ef3d75c6aa3630ba11",
    "P2": "b36d3d6fa3ace3fa53a263fc4f056b7f814d20b58353877089675f3a41fa81e0",
    "P3": "65081b47678a454e50fd6816cd0b2b9e59167702c8382152dfa7ba37cf22b39f",
    "P4": "622d57fffe514efce1c30d71f53a59104ffc0e39a6de42993b4ff0af52b13578",
    "P5": "2afea2cccdd3e009180f2a021d1ff1b288f1fc0b002503138e1199ef08772272",
    "P6": "c0abc5a8a687ba6eb9e90a4d3a7eae7761dedcd7ed83df6bbd2912d64cec2acc",
}


def outcome_digest(outcome) -> str:
    data = outcome.to_dict(include_timings=False)
    text = json.dumps({k: data[k] for k in KEYS if k in data}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("variant", sorted(NOMINAL_DIGESTS))
def test_nominal_outcome_json_is_bit_identical(nominal_run, variant):
    assert outcome_digest(nominal_run(variant)) == NOMINAL_DIGESTS[variant]
