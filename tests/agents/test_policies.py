"""Report policies (``agents``): scripted policies on both action types, the best-response search on
a known utility curve, and :class:`agents.BestResponse` on the compact scenario."""

from __future__ import annotations

import numpy as np
import pytest

import aam_vcg_env
from aam_vcg_env.actions import ActionCodec
from agents import BestResponse, Constant, RandomMultiplier, ReportPolicy, Truthful, search_best_response

GRID = tuple(float(v) for v in np.logspace(-2, 2, 9))


def codec(action_type: str, report: str = "scalar") -> ActionCodec:
    return ActionCodec(action_type, report, (0.01, 100.0), GRID)


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_scripted_policies_report_what_they_say(action_type):
    c = codec(action_type)
    observation = np.zeros(3)
    assert all(isinstance(p, ReportPolicy) for p in (Truthful(c), Constant(10.0, c), RandomMultiplier(c, seed=0)))
    np.testing.assert_allclose(c.to_multiplier(Truthful(c).act(observation)), [1.0, 1.0])
    np.testing.assert_allclose(c.to_multiplier(Constant(10.0, c).act(observation)), [10.0, 10.0])
    draws = [c.to_multiplier(RandomMultiplier(c, seed=3).act(observation)) for _ in range(2)]
    np.testing.assert_array_equal(draws[0], draws[1])  # seeded: the same draw
    assert 0.01 <= draws[0][0] <= 100.0


def test_constant_refuses_a_bad_multiplier():
    with pytest.raises(ValueError, match="positive"):
        Constant(-1.0, codec("continuous"))


def test_search_finds_the_peak_of_a_known_curve():
    """``u(lambda) = -(log10 lambda - 0.5)^2``: the best report is ``10**0.5``, the truthful utility -0.25."""
    result = search_best_response(lambda lam: -((np.log10(lam) - 0.5) ** 2), refine_tol=1e-3, max_refine_evals=30)
    assert result.multiplier == pytest.approx(10**0.5, rel=1e-2)
    assert result.truthful_utility == pytest.approx(-0.25)
    assert result.regret == pytest.approx(0.25, abs=1e-3)
    assert np.all(np.diff(result.multipliers) > 0) and len(result.utilities) == len(result.multipliers)


def test_best_response_on_the_discrete_grid_of_the_compact_scenario():
    env = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, variant="P1", action_type="discrete")
    env.reset(seed=0)
    result = BestResponse(env, agent=1).search()
    assert list(result.multipliers) == list(GRID) and result.multiplier in GRID
    assert result.utility == max(result.utilities) and result.utility >= result.truthful_utility
