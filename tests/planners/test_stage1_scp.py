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
from planners.solvers.piqp_sparse import PiqpQP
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


class FailsFirstSolve:
    """One of :class:`CentralSCP`'s PIQP solvers whose first solve after each ``reset()`` (one per
    Stage 1) runs PIQP with a 1-iteration limit: a real PIQP failure ("max_iter_reached"), on every
    machine. Every other solve is the solver's own."""

    def __init__(self, qp: PiqpQP) -> None:
        self.qp, self.armed = qp, True
        self.stalled = PiqpQP({**qp.settings, "max_iter": 1})
        self.failed = 0

    def reset(self) -> None:
        self.qp.reset()
        self.stalled.reset()
        self.armed = True

    def solve(self, *args, **kwargs):
        if self.armed:
            self.armed, self.failed = False, self.failed + 1
            solution = self.stalled.solve(*args, **kwargs)
            assert not solution.solved, "one PIQP iteration solved the QP: the failure did not happen"
            return solution
        return self.qp.solve(*args, **kwargs)


def with_stalling_fine_qp(scp: CentralSCP) -> CentralSCP:
    scp._fine_qp = FailsFirstSolve(scp._fine_qp)
    return scp


class StallingFineCache(planners.MechanismCache):
    """A solver cache whose SCP Stage 1 solvers stall on their first fine QP of every Stage 1."""

    def solver(self, kind, shape):
        built = super().solver(kind, shape)
        if kind is CentralSCP and not isinstance(built._fine_qp, FailsFirstSolve):
            with_stalling_fine_qp(built)
        return built


def test_a_fine_step_retried_coarse_keeps_its_rows(compact2):
    """A fine QP that fails is retried coarse and the SCP goes on: it converges on a later plain fine
    step, at the point the unstalled SCP reaches. (A retried step that kept no rows once raised a
    TypeError out of planners.run through the KKT test, found by the full-size Monte Carlo where one
    fine QP happened to stall on one machine; the retried step keeps its rows and the KKT test is
    not run on it.) The failure is made here: the first fine QP stops after one PIQP iteration."""
    problem, weights, shape = compact2
    guess = TrajectorySet(*initial_guess(problem))
    plain = CentralSCP(shape).solve(problem, weights, guess)
    scp = with_stalling_fine_qp(CentralSCP(shape))
    result = scp.solve(problem, weights, guess)
    assert scp._fine_qp.failed == 1
    assert plain.record.success, plain.record
    assert result.record.success and result.record.return_status == "converged (1 fine QPs retried coarse)"
    assert result.objective == pytest.approx(plain.objective, rel=1e-6)


def test_a_run_whose_stage1_retries_a_fine_step_is_ok(compact_run):
    """The whole mechanism with every Stage 1 (the allocation's and each leave-one-out run's) stalling
    on its first fine QP: ok, each Stage 1 says so, and the numbers are the unstalled run's to the
    SCP's own tolerance."""
    reference = compact_run("P4", stage1_solver="scp")
    cache = StallingFineCache()
    outcome = planners.run(reference.problem, [1.0, 100.0], "P4", cache=cache, stage1_solver="scp")
    assert outcome.status is planners.Status.OK, outcome.message
    stage1 = [r for r in outcome.solver_records if r.stage == "stage1"]
    assert len(stage1) == 1 + outcome.n_agents
    assert all(r.return_status == "converged (1 fine QPs retried coarse)" for r in stage1), stage1
    # the SCP stops at a relative cost change of 1e-7 along flat directions, so another path to the
    # same fixed point ends within about 1e-6 of V (1.4e-6 here; as far as two machines differ)
    scale = abs(reference.social_valuation)
    assert abs(outcome.social_valuation - reference.social_valuation) <= 1e-5 * scale
    np.testing.assert_allclose(outcome.transfer, reference.transfer, atol=1e-5 * scale)
