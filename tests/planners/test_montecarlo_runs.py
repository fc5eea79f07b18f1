"""Sampled paper-montecarlo scenarios (docs/design.md#scenarios): never a crash, never silently unsafe.

The default suite runs P4 on ``DEFAULT_MC_SEEDS``; ``-m slow`` runs every variant on ``SLOW_MC_SEEDS``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import DEFAULT_MC_SEEDS, SLOW_MC_SEEDS, montecarlo_case

import planners
from planners import scenarios
from planners.mechanism.allocation import costs_of
from planners.problem import reported_weights
from planners.results import TrajectorySet
from planners.safety import check_safety, obstacle_clearance, pairwise_min_distance


def check_outcome(outcome: planners.Outcome, problem: planners.Problem) -> None:
    """The contract of any outcome, whatever its status."""
    assert isinstance(outcome.status, planners.Status)
    assert outcome.n_agents == problem.n_agents
    assert outcome.states.shape == (problem.n_agents, problem.horizon + 1, 4)
    data = json.loads(json.dumps(outcome.to_dict()))
    assert data["status"] == outcome.status.value
    if outcome.status is planners.Status.OK:
        assert outcome.safe, outcome.safety.violations
        assert outcome.min_separation >= 2 * problem.radius - 1e-6
        assert outcome.min_obstacle_clearance >= problem.radius - 1e-6
        assert planners.check_outcome_identities(data) == []
        # the safety verdict is the executed trajectories' own
        assert check_safety(problem, outcome.states, outcome.controls).safe
    elif outcome.status is planners.Status.PIVOT_FAILED:
        assert outcome.safe and "fallback" in outcome.pivot_source and outcome.message
    elif outcome.status is planners.Status.UNSAFE:
        assert not outcome.safe and outcome.safety.violations and outcome.message
    else:  # no allocation or no execution: NaN numbers, never a wrong one
        assert not outcome.safe and outcome.message
        assert np.all(np.isnan(outcome.true_cost)) and np.all(np.isnan(outcome.utility))


def test_montecarlo_case_is_deterministic():
    (p1, lam1, liar1), (p2, lam2, liar2) = montecarlo_case(3), montecarlo_case(3)
    assert planners.problem_to_dict(p1) == planners.problem_to_dict(p2)
    assert lam1 == lam2 and liar1 == liar2
    assert lam1[liar1] == scenarios.NOMINAL_MISREPORT
    assert sorted(lam1) == [1.0] * (p1.n_agents - 1) + [scenarios.NOMINAL_MISREPORT]


@pytest.mark.parametrize("seed", DEFAULT_MC_SEEDS)
def test_montecarlo_p4(montecarlo_run, seed):
    problem, _, _ = montecarlo_case(seed)
    outcome = montecarlo_run(seed, "P4")
    check_outcome(outcome, problem)
    assert outcome.status is planners.Status.OK, outcome.message  # a worked run: never unsafe, no failed pivot
    assert outcome.central_calls == 17


@pytest.mark.slow
@pytest.mark.parametrize("variant", planners.VARIANTS)
@pytest.mark.parametrize("seed", SLOW_MC_SEEDS)
def test_montecarlo_sweep(montecarlo_run, seed, variant):
    problem, _, _ = montecarlo_case(seed)
    outcome = montecarlo_run(seed, variant)
    check_outcome(outcome, problem)
    assert outcome.status is planners.Status.OK, outcome.message


def test_p5_joint_qp_solves_montecarlo_seed4(montecarlo_run):
    """PIQP once stopped at its iteration limit here (before the IPOPT fallback of the QPs and the
    MUMPS settings of Stage 1); the joint QP is feasible by construction, so the run must be ok."""
    outcome = montecarlo_run(4, "P5")
    assert outcome.status is planners.Status.OK, outcome.message


# -- Stage-1 quality on seed 0 ---------------------------------------------------------------------------
STEP = 1e-3


def stage1_step(seed: int, outcome: planners.Outcome):
    """The point ``nominal + STEP (final - nominal)`` on the segment from the Stage-1 nominal to the
    final corridor allocation, and the reported social cost at both ends of the step."""
    problem, lam, _ = montecarlo_case(seed)
    weights = [reported_weights(a, [lam[i], lam[i]]) for i, a in enumerate(problem.agents)]
    nominal, final = outcome.allocation.nominal, outcome.allocation.trajectories
    point = TrajectorySet(
        nominal.states + STEP * (final.states - nominal.states),
        nominal.controls + STEP * (final.controls - nominal.controls),
    )
    return problem, point, costs_of(problem, weights, nominal).sum(), costs_of(problem, weights, point).sum()


def test_montecarlo_seed0_step_towards_allocation_is_stage1_feasible(montecarlo_run):
    """Precondition of the stationarity test below: the stepped point satisfies every Stage-1 constraint
    (pairwise 2r + delta, obstacles r + delta, bounds, dynamics, start and landing), up to 1e-6 m:
    Stage 1 sits on its constraints and the final corridors are only 2r + delta/2 apart, so the
    1e-3 step can cut into the margin by up to 1e-3 * delta/2."""
    outcome = montecarlo_run(0, "P4")
    assert outcome.ok, outcome.message
    problem, point, _, _ = stage1_step(0, outcome)
    delta = problem.separation_margin
    assert pairwise_min_distance(point.positions) >= 2 * problem.radius + delta - 1e-6
    assert obstacle_clearance(problem, point.positions) >= problem.radius + delta - 1e-6
    report = check_safety(problem, point.states, point.controls, tol=1e-7)
    assert report.safe, report.violations


def test_montecarlo_seed0_stage1_is_locally_optimal(montecarlo_run):
    outcome = montecarlo_run(0, "P4")
    _, _, nominal_cost, stepped_cost = stage1_step(0, outcome)
    # a KKT point admits no first-order decrease along a feasible direction beyond the solver
    # tolerance (IPOPT tol 1e-8 on the scaled cost); with MUMPS' default scaling IPOPT stopped
    # at a point where this step gained 1.5e-5 relative, now it gains about 2e-9
    assert stepped_cost >= nominal_cost * (1 - 1e-8)
