"""planners.corridors.screened_qp: the corridor QP with screened rows and check-and-add is the corridor
QP with every row (the symbolic one), and the Stage-2 claims are the least split the trajectory allows."""

from __future__ import annotations

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.corridors.corridor_qp import CorridorData, CorridorQP, CorridorShape, least_mixing
from planners.corridors.screened_qp import ScreenedCorridorQP, ScreenedShape
from planners.errors import ValidationError
from planners.geometry.halfspaces import build_halfspaces


@pytest.fixture(scope="module")
def queue():
    """paper-scaling N = 4 with the x100 misreport: its halfspaces and nominal trajectories."""
    problem = scenarios.paper_scaling(4)
    outcome = planners.run(problem, [1.0, 1.0, 1.0, 100.0], "P4")
    assert outcome.ok, outcome.message
    nominal = outcome.allocation.nominal
    return problem, outcome, build_halfspaces(problem, nominal.positions, nominal.states)


def solve_both(queue, agent: int, fixed: bool, margin: float):
    problem, outcome, halfspaces = queue
    nominal = outcome.allocation.nominal
    others = [b for b in range(problem.n_agents) if b != agent]
    dims = (problem.horizon, problem.n_agents - 1, len(problem.obstacles), problem.dynamics.dt)
    shape = CorridorShape(*dims, inter_sample=True, fixed_mixing=fixed)
    low, high = halfspaces.mixing_bounds()
    if fixed:
        low = high = outcome.allocation.mixing[agent, others]
    else:
        low, high = low[agent, others], high[agent, others]
    spec = problem.agents[agent]
    rows = CorridorData.for_agent(halfspaces, agent)
    args = ("stage2", spec, problem.dynamics, (spec.Q, spec.Qf, spec.R), rows, low, high)
    guess = (nominal.states[agent], nominal.controls[agent])
    screened = ScreenedCorridorQP(ScreenedShape(shape, margin))
    plans = [qp.solve(*args, *guess, tie_break=1e-6) for qp in (CorridorQP(shape), screened)]
    return plans, screened, rows, low, high, problem.dynamics.dt


@pytest.mark.parametrize("fixed", [False, True])
@pytest.mark.parametrize("margin", [5.0, 0.0])
def test_screened_rows_give_the_full_qp(queue, fixed, margin):
    """Agent 1 sits between two others: with rows near the guess only (or none but the binding ones,
    margin 0) the QP ends where the QP with every row does."""
    (full, screened), solver, rows, low, high, dt = solve_both(queue, 1, fixed, margin)
    assert full.record.success and screened.record.success, (full.record, screened.record)
    # PIQP's relative tolerance is 1e-9 (1.1e-9 apart measured at margin 0); without the rows it adds: 3e-3 lower
    assert screened.cost == pytest.approx(full.cost, rel=1e-8)
    assert np.abs(screened.states - full.states).max() < 1e-3  # m: a flat optimum, set to PIQP's tolerance
    claimed = [least_mixing(rows, plan.states, dt, low, high) for plan in (full, screened)]
    assert np.abs(claimed[0] - claimed[1]).max() < 1e-3
    if fixed:
        np.testing.assert_array_equal(screened.mixing, low)


def test_rows_left_out_are_added_until_every_row_holds(queue):
    """With margin 0 the guess's binding rows only start the QP; the solution violates rows it left out
    and they are added (more than one QP), and every row of the full QP holds at the end."""
    (full, screened), solver, rows, low, high, dt = solve_both(queue, 1, False, 0.0)
    assert solver.rounds > 1 and "QPs" in screened.record.return_status, screened.record
    least = least_mixing(rows, screened.states, dt, low, high)
    assert np.all(least <= high + 1e-9)  # every pair row holds with some split in the bounds


def test_least_mixing_is_the_boundary_of_the_rows(queue):
    """The claim moves the split plane onto the trajectory where a row binds and stays at mu_lo elsewhere."""
    (full, _), _, rows, low, high, dt = solve_both(queue, 1, False, 5.0)
    mu = least_mixing(rows, full.states, dt, low, high)
    assert np.all(mu >= low) and np.all(mu <= high)
    lhs = np.einsum("bkc,kc->bk", rows.normal, full.states[:, :2]) - rows.offset
    slack = rows.gap * mu - lhs  # >= 0: the sample row holds with the claimed split
    assert slack.min() > -1e-9
    assert np.any(mu > low + 1e-3), "some row of the middle agent binds"


def test_screen_margin_is_checked():
    with pytest.raises(ValidationError, match="corridor_screen_margin"):
        planners.MechanismOptions(corridor_screen_margin=-1.0)
    with pytest.raises(ValidationError, match="corridor_screen_margin"):
        planners.MechanismOptions(corridor_screen_margin="wide")
    assert planners.MechanismOptions(corridor_screen_margin=float("inf")).corridor_screen_margin == float("inf")
