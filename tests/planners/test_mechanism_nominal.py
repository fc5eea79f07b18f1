"""The paper's nominal case (agent 2 reports x100) under every variant
(docs/design.md#variants, #the-nominal-case-seen-through-the-mechanism).

Each variant runs once per session (``nominal_run``, shared across xdist workers).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.variants import VARIANT_SPECS

#: central calls on the nominal N = 3 case, counted as the paper does
EXPECTED_CALLS = {"P1": 5, "P2": 4, "P3": 8, "P4": 17, "P5": 12, "P6": 13}  # P6: K (N + 1) + 1, K = 3 orders reached


def independent_min_separation(states: np.ndarray) -> float:
    n = states.shape[0]
    return min(
        float(np.linalg.norm(states[i, :, :2] - states[j, :, :2], axis=-1).min())
        for i in range(n)
        for j in range(i + 1, n)
    )


def independent_clearance(problem: planners.Problem, states: np.ndarray) -> float:
    return min(
        float((np.linalg.norm(states[i, :, :2] - obs.center, axis=-1) - obs.radius).min())
        for i in range(states.shape[0])
        for obs in problem.obstacles
    )


def test_nominal_report_profile():
    assert scenarios.nominal_multipliers() == [1.0, 1.0, 100.0]


@pytest.mark.parametrize("variant", planners.VARIANTS)
def test_status_ok_and_safe(nominal_run, variant):
    outcome = nominal_run(variant)
    assert outcome.status is planners.Status.OK, outcome.message
    assert outcome.ok and outcome.safe
    assert outcome.safety.violations == ()
    assert outcome.variant == variant
    assert outcome.states.shape == (3, 221, 4) and outcome.controls.shape == (3, 220, 2)


@pytest.mark.parametrize("variant", planners.VARIANTS)
def test_separation_and_clearance(nominal_run, nominal_problem, variant):
    outcome = nominal_run(variant)
    r = nominal_problem.radius
    assert outcome.min_separation >= 2 * r - 1e-6
    assert outcome.min_obstacle_clearance >= r - 1e-6
    # the reported margins are the executed trajectories' own, recomputed here independently
    assert outcome.min_separation == pytest.approx(independent_min_separation(outcome.states), abs=1e-12)
    assert outcome.min_obstacle_clearance == pytest.approx(
        independent_clearance(nominal_problem, outcome.states), abs=1e-12
    )
    # the tunnel is single file: the binding pair really is at 2r (the constraint is active)
    assert outcome.min_separation < 2 * r + 0.01


@pytest.mark.parametrize("variant", planners.VARIANTS)
def test_central_calls(nominal_run, variant):
    outcome = nominal_run(variant)
    n = 3
    if variant == "P6":  # one joint QP per reference candidate per range evaluation, the allocation's re-solve
        K = outcome.allocation.candidates
        assert outcome.central_calls == K * (n + 1) + 1 == EXPECTED_CALLS[variant]
        return
    per_run = VARIANT_SPECS[variant].calls
    loo = 0 if variant == "P1" else n * per_run(n - 1)
    assert outcome.central_calls == per_run(n) + loo == EXPECTED_CALLS[variant]
    if variant == "P4":
        assert outcome.central_calls == n**2 + 2 * n + 2


@pytest.mark.parametrize("variant", planners.VARIANTS)
def test_reported_cost_is_multiplier_times_true_cost(nominal_run, nominal_multipliers, variant):
    """Scalar reports scale Q, Qf and R together, so the executed plan is the allocation and
    ``J(y*, lambda theta) = lambda J(executed, theta)``."""
    outcome = nominal_run(variant)
    np.testing.assert_allclose(outcome.reported_cost, np.array(nominal_multipliers) * outcome.true_cost, rtol=1e-6)


@pytest.mark.parametrize("variant", planners.VARIANTS)
def test_outcome_identities_hold(nominal_run, variant):
    outcome = nominal_run(variant)
    data = json.loads(json.dumps(outcome.to_dict()))
    assert planners.check_outcome_identities(data) == []
    scale = float(outcome.reported_cost.sum())
    others = outcome.reported_cost.sum() - outcome.reported_cost
    if variant == "P1":
        np.testing.assert_array_equal(outcome.transfer, 0.0)
    else:
        np.testing.assert_allclose(outcome.transfer, others - outcome.pivot_cost, atol=1e-12 * scale)
    np.testing.assert_allclose(outcome.utility, -outcome.true_cost - outcome.transfer, atol=1e-12 * scale)


#: a pivot cost's tolerance relative to itself: the pipeline is a local solver stopped at a 1e-7
#: relative cost change (SCP), and its transfers moved by up to 6.5e-6 of the reported social cost
#: when Stage 1's solver changed (docs/performance.md); a transfer this close to zero is zero
PIVOT_RTOL = 2e-6


@pytest.mark.parametrize("variant", ["P2", "P3", "P4", "P5"])
def test_transfers_are_charges(nominal_run, variant):
    """Agents 2 and 3 delay someone in the single-file tunnel: their transfers are positive charges,
    from the leave-one-out pipeline. Agent 1 lands last and delays nobody measurably: its transfer is
    zero within the pipeline's tolerance. (It was +169 under P4 and +185 under P2, 4e-7 of its pivot
    cost, under the paper's sampled-only safety; with the inter-sample default the run without it ends
    about 390 above the others' cost in ``y*``, 9e-7: a small credit, the local-optimum pivot of
    docs/design.md#transfers.)"""
    outcome = nominal_run(variant)
    assert np.all(outcome.transfer[1:] > 1e-5 * outcome.pivot_cost[1:]), outcome.transfer
    assert abs(outcome.transfer[0]) <= PIVOT_RTOL * outcome.pivot_cost[0], outcome.transfer
    assert outcome.pivot_source == ("pipeline",) * 3


def test_p1_is_p4_without_transfers(nominal_run):
    p1, p4 = nominal_run("P1"), nominal_run("P4")
    np.testing.assert_array_equal(p1.states, p4.states)
    np.testing.assert_array_equal(p1.reported_cost, p4.reported_cost)
    assert p1.central_calls == p4.central_calls - 3 * VARIANT_SPECS["P4"].calls(2)


def test_p5_social_cost_not_above_p4(nominal_run):
    """P5 optimises the joint split over the same Stage-1 corridors; P4's reconciled split is feasible for it."""
    p4, p5 = nominal_run("P4"), nominal_run("P5")
    np.testing.assert_array_equal(p4.allocation.nominal.states, p5.allocation.nominal.states)
    total4, total5 = float(p4.reported_cost.sum()), float(p5.reported_cost.sum())
    assert total5 <= total4 * (1 + 1e-9)


def test_corridor_variants_close_to_stage1(nominal_run):
    """On the nominal case P3, P4 and P5 differ from the Stage-1 costs (P2) by about 1e-4 relative at
    most, and the corridor costs never exceed Stage 1's by more than tolerance (the nominal trajectory
    is feasible in every corridor; docs/design.md#the-nominal-case-seen-through-the-mechanism)."""
    stage1 = nominal_run("P2").reported_cost
    for variant in ("P3", "P4", "P5"):
        reported = nominal_run(variant).reported_cost
        np.testing.assert_allclose(reported, stage1, rtol=1e-4)
        assert reported.sum() <= stage1.sum() * (1 + 1e-9)


def test_determinism_fresh_solver_cache(nominal_run, nominal_problem, nominal_multipliers):
    """A fresh run with a new MechanismCache reproduces the session's run (possibly computed by
    another xdist worker process) to 1e-12."""
    cached = nominal_run("P1")
    fresh = planners.run(nominal_problem, nominal_multipliers, "P1", cache=planners.MechanismCache())
    assert fresh.status is cached.status
    for name in ("states", "controls", "true_cost", "reported_cost", "transfer", "utility"):
        np.testing.assert_allclose(getattr(fresh, name), getattr(cached, name), rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(fresh.allocation.mixing, cached.allocation.mixing, rtol=1e-12, atol=1e-12)
    assert fresh.min_separation == pytest.approx(cached.min_separation, abs=1e-12)
    assert fresh.central_calls == cached.central_calls
