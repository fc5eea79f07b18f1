"""P6 (planners.mechanism.strategyproof): truth is dominant up to the QP tolerance, transfers are >= 0.

The tolerance: each candidate is a convex QP solved by PIQP to ``eps_abs = 1e-9`` on the cost
normalized to one, and the tie-break moves the optimum by at most ``tie_break / 4 = 2.5e-7`` of
the normalized cost, so a misreport can gain at most about ``IC_RTOL = 1e-6`` of ``|u_i|``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planners
from planners import scenarios
from planners.cache import MechanismCache
from planners.mechanism import strategyproof as strategyproof_module
from planners.mechanism.strategyproof import (
    TWIN_TIE,
    ReferenceRange,
    allocate_in_range,
    build_reference_range,
    reference_range,
)
from planners.problem import reported_weights
from planners.stage1.initial_guess import initial_guess
from planners.stage1.solve import solve_stage1

IC_RTOL = 1e-6
SCALAR = (0.1, 0.3, 3.0, 10.0, 100.0)
PER_TERM = ((0.1, 10.0), (10.0, 0.1), (3.0, 3.0))


def misreports(n: int, agent: int):
    for lam in SCALAR:
        multipliers = [(1.0, 1.0)] * n
        multipliers[agent] = (lam, lam)
        yield multipliers
    for lam in PER_TERM:
        multipliers = [(1.0, 1.0)] * n
        multipliers[agent] = lam
        yield multipliers


def largest_gains(problem: planners.Problem, variant: str, **options) -> np.ndarray:
    """Per agent, the largest ``(u_i(lie) - u_i(truth)) / |u_i(truth)|`` over the misreport grid."""
    n = problem.n_agents
    truth = planners.run(problem, [1.0] * n, variant, **options)
    assert truth.ok, truth.message
    gains = np.full(n, -np.inf)
    for agent in range(n):
        for multipliers in misreports(n, agent):
            lie = planners.run(problem, multipliers, variant, **options)
            assert lie.ok, lie.message
            gains[agent] = max(gains[agent], (lie.utility[agent] - truth.utility[agent]) / abs(truth.utility[agent]))
            if variant == "P6":  # t_i >= 0 for everyone, in every profile
                assert lie.transfer.min() >= -IC_RTOL * abs(lie.reported_cost.sum()), lie.transfer
    return gains


@pytest.fixture(scope="module")
def compact3():
    return scenarios.get("compact", n_agents=3)


def test_p6_finds_the_optimum_over_every_order(compact3):
    """Every passing order enumerated, each candidate a convex QP: the allocation is the lowest
    reported social cost among the candidates, each solved alone by another solver (IPOPT)."""
    lam = [1.0, 4.0, 0.5]
    outcome = planners.run(compact3, lam, "P6", stage1_orders="all")
    assert outcome.ok and outcome.allocation.candidates >= 2
    options = planners.MechanismOptions(stage1_orders="all", qp_backend="ipopt")
    cache = MechanismCache()
    full = reference_range(compact3, options, cache)
    weights = [reported_weights(a, (m, m)) for a, m in zip(compact3.agents, lam, strict=True)]
    alone = []
    for candidate in full.candidates:
        single = allocate_in_range(compact3, weights, ReferenceRange((candidate,), (), (), 0.0), options, cache)
        assert single.ok, single.message
        alone.append(float(np.sum(single.reported_cost)))
    best = int(np.argmin(alone))
    assert float(np.sum(outcome.reported_cost)) == pytest.approx(alone[best], rel=1e-6)
    assert outcome.allocation.stage1_order == full.candidates[best].order
    assert outcome.to_dict()["stage1_order"] == list(full.candidates[best].order)
    # a different start order does give a different corridor set (the range is not one point)
    assert max(alone) > min(alone) * (1 + 1e-6)


def test_truth_is_dominant_under_p6_and_not_under_p1(compact3):
    p6 = largest_gains(compact3, "P6", stage1_orders="all")
    assert np.all(p6 <= IC_RTOL), p6
    p1 = largest_gains(compact3, "P1", stage1_orders="all")
    assert p1.max() > 100 * IC_RTOL, p1  # without transfers a misreport pays, far beyond tolerance


def test_p6_uses_the_public_reference_not_the_reports(compact3):
    """The range is built once per scenario and does not move with the reports."""
    cache = MechanismCache()
    options = planners.MechanismOptions(stage1_orders=2)
    first = reference_range(compact3, options, cache)
    planners.run(compact3, [100.0, 1.0, 0.1], "P6", cache=cache, stage1_orders=2)
    assert reference_range(compact3, options, cache) is first
    # a scenario with another public reference gets another range
    agents = tuple(
        planners.AgentSpec(a.x0, a.goal, a.landing_step, a.Q, a.Qf, a.R, reference=(10 * a.Q, 10 * a.Qf, a.R))
        for a in compact3.agents
    )
    other = planners.Problem(agents, compact3.dynamics, compact3.radius, compact3.obstacles, name="ref")
    assert reference_range(other, options, cache) is not first
    data = planners.problem_to_dict(other)
    assert data["agents"][0]["reference"]["Q"][0][0] == 10 * compact3.agents[0].Q[0, 0]
    assert np.array_equal(planners.problem_from_dict(data).agents[0].reference[0], agents[0].reference[0])
    assert "reference" not in planners.problem_to_dict(compact3)["agents"][0]


def test_bad_reference_names_the_field(compact3):
    a = compact3.agents[0]
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(a.x0, a.goal, a.landing_step, a.Q, a.Qf, a.R, reference=(-a.Q, a.Qf, a.R))
    assert excinfo.value.field == "reference.Q"
    data = planners.problem_to_dict(compact3)
    data["agents"][1]["reference"] = {"Q": [1, 1, 1, 1]}
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert excinfo.value.field == "agents[1].reference.R"


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), agent=st.integers(0, 1), lam=st.sampled_from(SCALAR + PER_TERM))
def test_no_misreport_beats_truth_on_monte_carlo_draws(seed, agent, lam):
    """Scenario draws of the paper's sampler (two agents, to stay cheap): every run solves, every
    transfer is >= 0 and the misreport gains nothing beyond the tolerance."""
    problem = scenarios.sample(np.random.default_rng(seed), n_agents=2)
    multipliers = [(1.0, 1.0), (1.0, 1.0)]
    multipliers[agent] = lam if isinstance(lam, tuple) else (lam, lam)
    truth = planners.run(problem, [1.0, 1.0], "P6", stage1_orders="all")
    lie = planners.run(problem, multipliers, "P6", stage1_orders="all")
    assert truth.ok and lie.ok, (truth.message, lie.message)
    for outcome in (truth, lie):
        assert outcome.transfer.min() >= -IC_RTOL * abs(outcome.reported_cost.sum())
    assert lie.utility[agent] <= truth.utility[agent] + IC_RTOL * abs(truth.utility[agent])


@pytest.mark.parametrize("shift, kept", [(0.5, (2, 1, 0)), (2.0, (0, 1, 2))])
def test_a_later_start_reaching_the_same_reference_keeps_the_first(monkeypatch, shift, kept):
    """On Monte Carlo draw 3 the starts of orders (2, 1, 0) and (0, 1, 2) reach the same reference
    point (objectives 3e-16 apart), so which one the range keeps must not turn on rounding: the later
    one, lowered by ``shift * TWIN_TIE`` here, replaces the first only when lower by more than
    ``TWIN_TIE``."""
    problem, _ = scenarios.montecarlo_case(3)
    options = planners.MechanismOptions().for_variant("P6")
    current = []

    def guess(problem, order=None, **kwargs):
        current.append(order)
        return initial_guess(problem, order, **kwargs)

    def solve(problem, weights, options, cache, start):
        result = solve_stage1(problem, weights, options, cache, start)
        if current[-1] == (0, 1, 2):
            return replace(result, objective=result.objective * (1 - shift * TWIN_TIE))
        return result

    monkeypatch.setattr(strategyproof_module, "initial_guess", guess)
    monkeypatch.setattr(strategyproof_module, "solve_stage1", solve)
    built = build_reference_range(problem, options, MechanismCache())
    assert (0, 1, 2) in current and (2, 1, 0) in current
    orders = [c.order for c in built.candidates]
    assert kept in orders and ({(2, 1, 0), (0, 1, 2)} - {kept}).isdisjoint(orders), orders
    assert any("passes as (0, 1, 2)" in reason for reason in built.dropped), built.dropped
