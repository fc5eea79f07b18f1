"""The SCP Stage 1 on its own: what it returns when it fails (the contract the IPOPT fallback
relies on) and how its separation rows are screened."""

from __future__ import annotations

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.problem import reported_weights
from planners.results import TrajectorySet
from planners.safety import pairwise_min_distance
from planners.stage1.initial_guess import initial_guess
from planners.stage1.nlp import CentralShape, central_start
from planners.stage1.scp import CentralSCP, SCPSettings


@pytest.fixture(scope="module")
def compact2():
    problem = scenarios.get("compact", n_agents=2)
    weights = [reported_weights(a, (1.0, 1.0)) for a in problem.agents]
    shape = CentralShape(problem.n_agents, problem.horizon, len(problem.obstacles), problem.dynamics.dt)
    return problem, weights, shape


def test_hitting_the_iteration_limit_returns_the_last_feasible_iterate(compact2):
    problem, weights, shape = compact2
    guess = TrajectorySet(*initial_guess(problem))
    result = CentralSCP(shape, SCPSettings(max_iterations=2)).solve(problem, weights, guess)
    assert not result.record.success
    assert result.record.return_status == "max_iterations; returned last feasible iterate 2"
    states = result.trajectories.states
    assert pairwise_min_distance(states[..., :2]) >= 2 * problem.radius + problem.separation_margin - 1e-4
    assert not np.array_equal(states, guess.states)  # an iterate, not the guess


def test_without_a_feasible_iterate_the_guess_is_returned(compact2):
    """Agents guessed on top of each other: the only step taken is elastic and still infeasible."""
    problem, weights, shape = compact2
    states, controls = (a.copy() for a in initial_guess(problem))
    states[1, 1:-1], controls[1] = states[0, 1:-1], controls[0]
    guess = TrajectorySet(states, controls)
    scp = CentralSCP(shape, SCPSettings(max_iterations=1))
    result = scp.solve(problem, weights, guess)
    assert not result.record.success
    if "returned the guess" in result.record.return_status:
        _, _, z0, _ = central_start(scp.layout, problem, weights, guess)  # the guess clipped into the bounds
        np.testing.assert_array_equal(result.trajectories.states, scp.layout.split(z0)[0])
    else:  # the elastic step happened to land on a feasible point: then it is that iterate
        assert result.record.return_status.endswith("returned last feasible iterate 1")


@pytest.mark.parametrize("inter_sample", [False, True])
def test_screened_rows_give_the_unscreened_solution(inter_sample):
    """Screening with check-and-add solves the full QP at every step: a tight screen (most rows
    left out at first and added when the solution violates them) and no screen end at the same
    objective, and every returned plan keeps every pair apart."""
    problem = scenarios.get("compact", n_agents=3)
    weights = [reported_weights(a, (1.0, 1.0)) for a in problem.agents]
    dims = (problem.n_agents, problem.horizon, len(problem.obstacles), problem.dynamics.dt)
    shape = CentralShape(*dims, inter_sample=inter_sample)
    guess = TrajectorySet(*initial_guess(problem))
    results = {
        margin: CentralSCP(shape, SCPSettings(screen_margin=margin)).solve(problem, weights, guess)
        for margin in (0.05, np.inf)
    }
    for result in results.values():
        assert result.record.success, result.record
        states = result.trajectories.states
        assert pairwise_min_distance(states[..., :2]) >= 2 * problem.radius + problem.separation_margin - 1e-6
    tight, full = results[0.05].objective, results[np.inf].objective
    assert abs(tight - full) <= 1e-6 * abs(full), (tight, full)


def test_a_fine_step_retried_coarse_keeps_its_rows():
    """Monte Carlo draw 31 with its x100 misreport: in one leave-one-out Stage 1 a fine QP stalls and is
    retried coarse. The retried step kept no rows, and the KKT test of the next line then raised a
    TypeError out of planners.run (found by the full-size Monte Carlo); now the run is ok. The stall
    is one of the sampled rows (the paper's sampled-only safety, the default when it was found); the
    inter-sample SCP of this draw does not reach it, so the regression pins the sampled semantics."""
    problem, liar = scenarios.montecarlo_case(31)
    multipliers = [1.0] * problem.n_agents
    multipliers[liar] = 100.0
    outcome = planners.run(problem, multipliers, "P4", inter_sample_safety=False)
    assert outcome.status is planners.Status.OK, outcome.message
    assert any("retried coarse" in r.return_status for r in outcome.solver_records if r.stage == "stage1")
