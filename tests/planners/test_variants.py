"""The variants table (planners.variants): the mechanism reads each variant's row, not its name."""

from __future__ import annotations

import numpy as np

import planners
from planners import scenarios
from planners.variants import VARIANT_SPECS, VariantSpec


def test_the_table_names_the_published_variants():
    assert planners.VARIANTS == ("P1", "P2", "P3", "P4", "P5", "P6") == tuple(VARIANT_SPECS)
    assert [spec.name for spec in VARIANT_SPECS.values()] == list(planners.VARIANTS)
    assert [v for v, s in VARIANT_SPECS.items() if not s.transfers] == ["P1"]
    assert [v for v, s in VARIANT_SPECS.items() if not s.corridors] == ["P2"]
    assert [v for v, s in VARIANT_SPECS.items() if s.in_range] == ["P6"]
    assert VARIANT_SPECS["P4"].calls(3) == 5 and VARIANT_SPECS["P5"].calls(7) == 3


def test_a_new_variant_is_one_row(monkeypatch, run_cache):
    """A row that combines existing parts (the even split of P3 without transfers) runs end to end,
    with no other change: the allocation is P3's and every transfer is zero."""
    monkeypatch.setitem(
        VARIANT_SPECS, "P3-no-transfers", VariantSpec("P3-no-transfers", "even", False, lambda n: 2, "guess", "test")
    )
    problem = scenarios.get("compact", n_agents=2)
    new = planners.run(problem, [1.0, 3.0], "P3-no-transfers")
    p3 = run_cache.get("compact2-P3-1-3", lambda: planners.run(problem, [1.0, 3.0], "P3"))
    assert new.ok and p3.ok, (new.message, p3.message)
    np.testing.assert_array_equal(new.states, p3.states)
    np.testing.assert_array_equal(new.transfer, np.zeros(2))
    assert np.all(np.isnan(new.pivot_cost)) and new.central_calls == 2
    assert p3.central_calls == 2 + 2 * 2  # the same pipeline, plus one leave-one-out run per agent
