"""planners.corridors.screened_joint_qp: P5's joint QP with screened rows and check-and-add is the joint
QP with every row (the symbolic one), in the QP itself and in a whole P5 run."""

from __future__ import annotations

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.corridors.joint_qp import JointCorridorQP, JointShape
from planners.corridors.screened_joint_qp import ScreenedJointQP, ScreenedJointShape
from planners.cost import trajectory_cost
from planners.errors import ValidationError
from planners.geometry.halfspaces import build_halfspaces
from planners.geometry.traffic import obstacle_count
from planners.solvers.settings import JOINT_QP_CHAIN


@pytest.fixture(scope="module")
def nominal_case():
    """paper-nominal with its nominal reports: the halfspaces and nominal trajectories of its P4 run."""
    problem = scenarios.get("paper-nominal")
    multipliers = scenarios.nominal_multipliers(problem.n_agents)
    outcome = planners.run(problem, multipliers, "P4")
    assert outcome.ok, outcome.message
    nominal = outcome.allocation.nominal
    lam = planners.problem.as_report_multipliers(multipliers, problem.n_agents)
    weights = [planners.problem.reported_weights(a, m) for a, m in zip(problem.agents, lam, strict=True)]
    return problem, weights, nominal, build_halfspaces(problem, nominal.positions, nominal.states)


@pytest.fixture(scope="module")
def full_solution(nominal_case):
    problem, weights, nominal, halfspaces = nominal_case
    solution = JointCorridorQP(joint_shape(problem)).solve(problem, weights, halfspaces, nominal, True, 1e-6)
    assert solution.record.success, solution.record
    return solution


def joint_shape(problem) -> JointShape:
    dims = (problem.n_agents, problem.horizon, obstacle_count(problem), problem.dynamics.dt)
    return JointShape(*dims, profile=JOINT_QP_CHAIN["piqp"][0], inter_sample=True)


def social_cost(problem, weights, trajectories) -> float:
    return sum(
        trajectory_cost(trajectories.states[i], trajectories.controls[i], a.goal, *weights[i])
        for i, a in enumerate(problem.agents)
    )


@pytest.mark.parametrize("margin", [1.0, 0.0])
def test_screened_rows_give_the_joint_qp(nominal_case, full_solution, margin):
    """With the items near the start only (or, at margin 0, only those binding there) the joint QP ends
    where the QP with every row does; at margin 0 the rows it left out and then violated were added."""
    problem, weights, nominal, halfspaces = nominal_case
    solver = ScreenedJointQP(ScreenedJointShape(joint_shape(problem), margin))
    screened = solver.solve(problem, weights, halfspaces, nominal, True, 1e-6)
    assert screened.record.success, screened.record
    full = social_cost(problem, weights, full_solution.trajectories)
    # PIQP at the relative tolerance 1e-11 (1.1e-10 and 5.1e-11 apart measured); without the rows it adds: lower
    assert social_cost(problem, weights, screened.trajectories) == pytest.approx(full, rel=1e-8)
    gap = screened.trajectories.states[..., :2] - full_solution.trajectories.states[..., :2]
    assert np.abs(gap).max() < 1e-2, np.abs(gap).max()  # m: where the cost is flat along a contact, weakly set
    split = screened.mixing + np.swapaxes(screened.mixing, 0, 1)  # mu_ij + mu_ji = 1 off the diagonal
    np.testing.assert_allclose(split, np.broadcast_to(1.0 - np.eye(3)[..., None], split.shape))
    if margin == 0.0:
        assert solver.rounds > 1 and "QPs" in screened.record.return_status, screened.record


def test_a_p5_run_is_the_one_with_every_row(nominal_case):
    """The whole P5 mechanism (the allocation's joint QP, one per pivot) with screened joint QPs and with
    the symbolic ones: the same social valuation, transfers and trajectories to the QPs' tolerance."""
    problem, _, _, _ = nominal_case
    multipliers = scenarios.nominal_multipliers(problem.n_agents)
    screened = planners.run(problem, multipliers, "P5")
    full = planners.run(problem, multipliers, "P5", joint_screen_margin=float("inf"))
    assert screened.ok and full.ok, (screened.message, full.message)
    assert screened.social_valuation == pytest.approx(full.social_valuation, rel=1e-8)
    np.testing.assert_allclose(screened.transfer, full.transfer, rtol=0, atol=1e-7 * abs(full.social_valuation))
    assert np.abs(screened.states[..., :2] - full.states[..., :2]).max() < 1e-3  # m


def test_joint_screen_margin_is_checked():
    for bad in (-1.0, "wide", True):
        with pytest.raises(ValidationError, match="joint_screen_margin"):
            planners.MechanismOptions(joint_screen_margin=bad)
    assert planners.MechanismOptions(joint_screen_margin=float("inf")).joint_screen_margin == float("inf")
    with pytest.raises(ValueError, match="profile"):
        ScreenedJointQP(ScreenedJointShape(JointShape(2, 10, 0, 0.5, profile="ipopt"), 1.0))
