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
#: computed on the code before the restructuring of issue 12, on this machine's build (numpy, CasADi 3.8.2
#: with IPOPT/MUMPS and PIQP); P5 and P6 after the joint QP's PIQP regularization floor (1e-8) and P6's
#: landing (they move on purpose: the joint QP is solved with another setting)
NOMINAL_DIGESTS = {
    "P1": "0f00509872a7c3d20306c869218e41d02c8953565f686fb30dd4c16419f82c90",
    "P2": "fef140b56c68a602683b4f526163cd656b8aa35973a65a680c9da9af0a2d0531",
    "P3": "5ec252003b81f0f278757662412d0b227d18fef854896ae76e8965e460408e42",
    "P4": "6c090a5afc42d00ea956c0b22b887773dd7def4afc04617847d143d0351252d4",
    "P5": "ba2d3cb40c0bef57506ec5b647f8810a6d5198528f779ebe505ad5e700ec35c0",
    "P6": "b70d7a9cc05047e6d9d65a61216b76bb748af10351124efc1ad3f84d897d53fc",
}


def outcome_digest(outcome) -> str:
    data = outcome.to_dict(include_timings=False)
    text = json.dumps({k: data[k] for k in KEYS if k in data}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("variant", sorted(NOMINAL_DIGESTS))
def test_nominal_outcome_json_is_bit_identical(nominal_run, variant):
    assert outcome_digest(nominal_run(variant)) == NOMINAL_DIGESTS[variant]
