"""The nominal outcome JSON of every variant, pinned by its SHA-256 (restructurings keep it bit-identical).

The digest is over ``json.dumps(outcome.to_dict(include_timings=False), sort_keys=True)``: every
number of the outcome JSON (the scenario, the per-agent costs, transfers and utilities, the executed
trajectories, the mixing) to the last bit. A change that is meant to move the numbers (a solver
setting, a new default) updates the digests here, and says so.
"""

from __future__ import annotations

import hashlib
import json

import pytest

#: computed on this machine's build (numpy, CasADi 3.8.2 with IPOPT/MUMPS and PIQP)
NOMINAL_DIGESTS = {
    "P1": "498b0559d4796a99ab8191625028b51a1ed4de37a5e68e2c7fe0c713322a5ac5",
    "P2": "be257264bd964ea418fee222b030e0ff9ece5410464873c05a2152ef095a16ad",
    "P3": "82b39e82beb7483f3112c90053d2de918facb7066c8fc13cfe1f212dc7825ca9",
    "P4": "2a344c51e5030ca6c88cc6479069b3f6590d0636ae0cb79768cdbc3195aec8a3",
    "P5": "1eaf778bbe577b3fd3cd76ca1d7379798ac4b090ffa99cf0a3f9e63a6608c380",
}


def outcome_digest(outcome) -> str:
    text = json.dumps(outcome.to_dict(include_timings=False), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@pytest.mark.parametrize("variant", sorted(NOMINAL_DIGESTS))
def test_nominal_outcome_json_is_bit_identical(nominal_run, variant):
    assert outcome_digest(nominal_run(variant)) == NOMINAL_DIGESTS[variant]
