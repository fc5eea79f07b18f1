"""Clarke-pivot transfers on hand-computable problems (docs/design.md#transfers).

- far lanes: the two agents never interact, so each one's cost is its single-agent LQ optimum,
  the pivot of ``i`` is the other's LQ optimum and every transfer is zero (all variants with transfers);
- swap: the agents must dodge each other, so each one's presence raises the other's cost and
  the transfer ``t_i = J_j(y*) - J_j(alone)`` is a positive charge;
- ``t_i = sum_{j != i} reported_cost_j - pivot_cost_i`` and the pivot does not depend on ``i``'s own report.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import far_lanes_problem, lq_optimum, swap_problem

import planners
from planners.mechanism.transfers import PIVOT_SOURCES
from planners.variants import VARIANT_SPECS

WITH_TRANSFERS = ("P2", "P3", "P4", "P5")


def single_agent_costs(problem: planners.Problem) -> np.ndarray:
    return np.array([lq_optimum(a, problem.dynamics, problem.horizon)[2] for a in problem.agents])


def clarke_identity_residual(outcome: planners.Outcome) -> np.ndarray:
    others = outcome.reported_cost.sum() - outcome.reported_cost
    return outcome.transfer - (others - outcome.pivot_cost)


# -- far lanes: no interaction, no transfer --------------------------------------------------------------
@pytest.mark.parametrize("variant", WITH_TRANSFERS)
def test_far_lanes_transfers_are_zero(small_run, variant):
    outcome = small_run("far", variant)
    assert outcome.ok, outcome.message
    scale = float(outcome.reported_cost.sum())
    np.testing.assert_allclose(outcome.transfer, 0.0, atol=1e-7 * scale)
    assert outcome.pivot_source == ("pipeline", "pipeline")


@pytest.mark.parametrize("variant", planners.VARIANTS)
def test_far_lanes_costs_are_single_agent_lq_optima(small_run, variant):
    """Reported and true costs equal the unconstrained single-agent optimum; so does the pivot (of the other)."""
    outcome = small_run("far", variant)
    alone = single_agent_costs(far_lanes_problem())
    np.testing.assert_allclose(outcome.reported_cost, alone, rtol=1e-6)
    np.testing.assert_allclose(outcome.true_cost, alone, rtol=1e-6)
    if variant != "P1":
        np.testing.assert_allclose(outcome.pivot_cost, alone[::-1], rtol=1e-6)


def test_far_lanes_trajectories_are_single_agent_lq_solutions(small_run):
    problem = far_lanes_problem()
    outcome = small_run("far", "P4")
    for i, agent in enumerate(problem.agents):
        states, controls, _ = lq_optimum(agent, problem.dynamics, problem.horizon)
        np.testing.assert_allclose(outcome.states[i], states, atol=1e-5)
        np.testing.assert_allclose(outcome.controls[i], controls, atol=1e-5)


def test_far_lanes_misreport_scales_reported_cost_but_not_transfer(small_run):
    """Reporting 3x the true weights triples the reported cost; with no interaction the transfer stays zero."""
    alone = single_agent_costs(far_lanes_problem())
    outcome = small_run("far", "P4", [3.0, 1.0])
    assert outcome.ok, outcome.message
    np.testing.assert_allclose(outcome.reported_cost, [3.0 * alone[0], alone[1]], rtol=1e-6)
    np.testing.assert_allclose(outcome.true_cost, alone, rtol=1e-6)
    np.testing.assert_allclose(outcome.pivot_cost, [alone[1], 3.0 * alone[0]], rtol=1e-6)
    np.testing.assert_allclose(outcome.transfer, 0.0, atol=1e-7 * outcome.reported_cost.sum())


def test_p1_has_no_transfers(small_run):
    outcome = small_run("swap", "P1")
    assert outcome.ok, outcome.message
    np.testing.assert_array_equal(outcome.transfer, 0.0)
    assert np.all(np.isnan(outcome.pivot_cost))
    np.testing.assert_allclose(outcome.utility, -outcome.true_cost, rtol=1e-15)


# -- swap: each agent's presence costs the other ---------------------------------------------------------
@pytest.mark.parametrize("variant", WITH_TRANSFERS)
def test_swap_transfers_are_positive_externalities(small_run, variant):
    outcome = small_run("swap", variant)
    assert outcome.ok, outcome.message
    alone = single_agent_costs(swap_problem())
    # each agent alone flies its LQ optimum: that is the other's pivot
    np.testing.assert_allclose(outcome.pivot_cost, alone[::-1], rtol=1e-6)
    # together, both pay for the detour: reported costs exceed the single-agent optimum
    assert np.all(outcome.reported_cost > alone * (1 + 1e-5))
    assert np.all(outcome.transfer > 1e-5 * outcome.reported_cost)
    # t_i is exactly the cost agent i imposes on the other agent
    np.testing.assert_allclose(outcome.transfer, outcome.reported_cost[::-1] - alone[::-1], rtol=1e-6)


@pytest.mark.parametrize("variant", WITH_TRANSFERS)
def test_swap_is_symmetric(small_run, variant):
    """The swap is symmetric under a half-turn: both agents pay the same (to solver tolerance)."""
    outcome = small_run("swap", variant)
    assert outcome.transfer[0] == pytest.approx(outcome.transfer[1], rel=1e-4)
    assert outcome.true_cost[0] == pytest.approx(outcome.true_cost[1], rel=1e-6)


# -- the identities --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["far", "swap"])
@pytest.mark.parametrize("variant", WITH_TRANSFERS)
def test_transfer_is_others_reported_cost_minus_pivot(small_run, name, variant):
    outcome = small_run(name, variant)
    scale = float(np.abs(outcome.reported_cost).sum())
    np.testing.assert_allclose(clarke_identity_residual(outcome), 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(outcome.utility, -outcome.true_cost - outcome.transfer, atol=1e-12 * scale)
    assert outcome.social_valuation == pytest.approx(-outcome.true_cost.sum(), rel=1e-14)


@pytest.mark.parametrize("variant", WITH_TRANSFERS)
def test_compact_transfer_identity_and_calls(compact_run, variant):
    outcome = compact_run(variant)
    assert outcome.ok, outcome.message
    scale = float(np.abs(outcome.reported_cost).sum())
    np.testing.assert_allclose(clarke_identity_residual(outcome), 0.0, atol=1e-12 * scale)
    n = outcome.n_agents
    per_run = VARIANT_SPECS[variant].calls
    assert outcome.central_calls == per_run(n) + n * per_run(n - 1)


def test_p4_call_count_is_n_squared_plus_2n_plus_2(small_run):
    n = 2
    assert small_run("swap", "P4").central_calls == n**2 + 2 * n + 2


# -- VCG: the pivot depends on the others' reports only ---------------------------------------------------
def test_pivot_independent_of_own_report(small_run):
    """With the cold leave-one-out guess (default), agent 0's report changes its own transfer only
    through the others' reported cost, never its pivot; agent 1's pivot scales with agent 0's report."""
    truthful = small_run("swap", "P4", [1.0, 1.0])
    lying = small_run("swap", "P4", [5.0, 1.0])
    assert lying.ok, lying.message
    assert lying.pivot_cost[0] == truthful.pivot_cost[0]  # bit for bit: the same leave-one-out problem
    alone = single_agent_costs(swap_problem())
    assert lying.pivot_cost[1] == pytest.approx(5.0 * alone[0], rel=1e-6)
    # agent 0's x5 report pushes agent 1 further out of the way: agent 0 pays more
    assert lying.transfer[0] > truthful.transfer[0]
    scale = float(lying.reported_cost.sum())
    np.testing.assert_allclose(clarke_identity_residual(lying), 0.0, atol=1e-12 * scale)


def test_best_pivot_transfers_are_nonnegative(small_run):
    outcome = small_run("swap", "P4", None, pivot="best")
    assert outcome.ok, outcome.message
    assert np.all(outcome.transfer >= 0.0)
    assert set(outcome.pivot_source) <= set(PIVOT_SOURCES) - {"fallback"}
    pipeline = small_run("swap", "P4")
    # here the leave-one-out pipeline is the better candidate, so both modes agree
    np.testing.assert_allclose(outcome.transfer, pipeline.transfer, rtol=1e-9)


# -- the pivot against an independent run on the problem without the agent ------------------------------------
PIVOT_CASES = [("paper-scaling", 3), ("paper-scaling", 4), ("compact", 3), ("compact", 4)]


@pytest.mark.parametrize(("family", "n_agents"), PIVOT_CASES, ids=[f"{f}-{n}" for f, n in PIVOT_CASES])
def test_pivot_equals_an_independent_run_without_the_agent(run_cache, nominal_run, family, n_agents):
    """``pivot_cost[i]`` is the others' reported social cost in a separate ``planners.run`` of P4 (default
    options) on ``problem.without(i)`` with the others' reports: the leave-one-out keeps the full
    horizon (``Problem.without``) and starts from the reduced problem's own documented guess, which
    is the order the full problem's ``"guess"`` candidate induces, so the two runs must agree.
    ``paper-scaling`` with N = 3 is ``paper-nominal``."""
    problem = planners.scenarios.get(family, n_agents=n_agents)
    lam = planners.scenarios.nominal_multipliers(n_agents)
    if (family, n_agents) == ("paper-scaling", 3):  # the nominal case: the session's shared run
        outcome = nominal_run("P4")
        assert planners.problem_to_dict(outcome.problem) == planners.problem_to_dict(problem)
    else:
        outcome = run_cache.get(f"pivot-{family}-{n_agents}", lambda: planners.run(problem, lam, "P4"))
    assert outcome.ok, outcome.message
    assert outcome.pivot_source == ("pipeline",) * n_agents
    for i in range(n_agents):
        reduced = problem.without(i)
        assert reduced.horizon == problem.horizon and reduced.n_agents == n_agents - 1
        alone = planners.run(reduced, [m for j, m in enumerate(lam) if j != i], "P4")
        assert alone.ok, (i, alone.message)
        assert outcome.pivot_cost[i] == pytest.approx(float(alone.reported_cost.sum()), rel=1e-9, abs=0), i
