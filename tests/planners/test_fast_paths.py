"""The fast paths against the straightforward ones: same or better objectives, feasible, safe,
and identical numbers with process-parallel leave-one-out runs. (Speed is in benchmarks/.)"""

from __future__ import annotations

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.baselines.opti_stage1 import solve_stage1_opti
from planners.problem import as_report_multipliers, reported_weights
from planners.results import TrajectorySet
from planners.safety import check_safety, pairwise_min_distance
from planners.stage1.initial_guess import initial_guess
from planners.stage1.passing_orders import candidate_orders
from planners.stage1.solve import solve_stage1


def sampled_only(solver: str) -> planners.MechanismOptions:
    """Stage-1 options with the paper's sampled-only rows (the Opti baseline's problem)."""
    return planners.MechanismOptions(stage1_solver=solver, inter_sample_safety=False)


@pytest.fixture(scope="module")
def compact3():
    problem = scenarios.get("compact", n_agents=3)
    lam = as_report_multipliers([1.0, 1.0, 100.0], 3)
    weights = [reported_weights(a, lam[i]) for i, a in enumerate(problem.agents)]
    return problem, weights


@pytest.fixture(scope="module")
def baseline(compact3):
    problem, weights = compact3
    return solve_stage1_opti(problem, weights)


def stage1_feasible(problem, result) -> None:
    states, controls = result.trajectories.states, result.trajectories.controls
    delta = problem.separation_margin
    assert pairwise_min_distance(states[..., :2]) >= 2 * problem.radius + delta - 1e-6
    report = check_safety(problem, states, controls, tol=1e-6)
    assert report.safe, report.violations


def test_opti_baseline_solves_and_is_feasible(compact3, baseline):
    problem, _ = compact3
    assert baseline.record.success, baseline.record
    stage1_feasible(problem, baseline)


class LocalOptimumGap(Exception):
    """The one failure the strict xfail expects: a local optimum above the reference, of the documented size."""


def assert_not_above(objective: float, reference: float, rtol: float, documented: tuple[float, float]) -> None:
    """``objective <= reference (1 + rtol)``; a gap inside ``documented`` raises :class:`LocalOptimumGap`,
    any other gap fails as an assertion (so neither a solver failure nor a new gap passes as the known one)."""
    gap = objective / reference - 1
    if gap > rtol:
        assert documented[0] <= gap <= documented[1], f"gap {gap:.3%} is not the documented local optimum"
        raise LocalOptimumGap(f"{gap:.3%} above the reference")


LOCAL_OPTIMUM = pytest.mark.xfail(
    strict=True,
    raises=LocalOptimumGap,
    reason="known limitation: from the documented staggered guess IPOPT ends in a local optimum 0.74 % "
    "above the Opti cold start on compact-3 (SCP from the same guess finds the better one)",
)


@pytest.mark.parametrize("solver", [pytest.param("ipopt", marks=LOCAL_OPTIMUM), "scp"])
def test_stage1_agrees_with_the_baseline(compact3, baseline, solver):
    """Within 0.1 % of the straightforward Opti solve, or better (both are local solvers)."""
    problem, weights = compact3
    fast = solve_stage1(problem, weights, sampled_only(solver), planners.MechanismCache())
    assert fast.record.success, fast.record
    stage1_feasible(problem, fast)
    assert_not_above(fast.objective, baseline.objective, 1e-3, (0.005, 0.01))


def test_scp_matches_ipopt_on_the_nominal_case():
    problem = scenarios.get("paper-nominal")
    lam = as_report_multipliers(scenarios.nominal_multipliers(), 3)
    weights = [reported_weights(a, lam[i]) for i, a in enumerate(problem.agents)]
    cache = planners.MechanismCache()
    ipopt = solve_stage1(problem, weights, sampled_only("ipopt"), cache)
    scp = solve_stage1(problem, weights, sampled_only("scp"), cache)
    # SCP itself converged (no IPOPT fallback); whether a fine QP of the way was retried coarse is a
    # matter of the CPU's floating point (it says so in the status: "converged (1 fine QPs ...)")
    assert scp.record.success and scp.record.return_status.startswith("converged"), scp.record
    stage1_feasible(problem, scp)
    assert abs(scp.objective - ipopt.objective) <= 1e-3 * abs(ipopt.objective)


def test_workers_give_identical_numbers():
    problem = scenarios.get("compact", n_agents=3)
    serial = planners.run(problem, [1, 1, 100], "P4")
    parallel = planners.run(problem, [1, 1, 100], "P4", workers=2)
    assert parallel.ok and serial.ok
    np.testing.assert_array_equal(parallel.transfer, serial.transfer)
    np.testing.assert_array_equal(parallel.pivot_cost, serial.pivot_cost)
    np.testing.assert_array_equal(parallel.states, serial.states)
    assert parallel.central_calls == serial.central_calls


def test_workers_validated():
    with pytest.raises(planners.ValidationError, match="workers"):
        planners.run(scenarios.get("compact", n_agents=2), [1, 1], "P4", workers=0)


def test_scp_recovers_from_a_guess_whose_tangent_qp_is_infeasible():
    """Two agents guessed on top of each other: at coincident points the tangent row has no
    normal (``0 >= 2r + delta``), so the plain QP is infeasible; the elastic QP takes the step and
    the solve still converges to a safe plan, saying so in its status."""
    problem = scenarios.get("compact", n_agents=2)
    weights = [reported_weights(a, (1.0, 1.0)) for a in problem.agents]
    states, controls = initial_guess(problem)
    states, controls = states.copy(), controls.copy()
    states[1, 1:-1], controls[1] = states[0, 1:-1], controls[0]
    result = solve_stage1(
        problem, weights, sampled_only("scp"), planners.MechanismCache(), TrajectorySet(states, controls)
    )
    assert result.record.success, result.record
    assert result.record.return_status.startswith("converged (") and "elastic" in result.record.return_status
    stage1_feasible(problem, result)


@pytest.mark.slow
def test_the_order_search_is_not_above_ipopt_on_scaling_five_with_the_misreport():
    """From the documented guess SCP keeps its queue and ends 10 % above IPOPT on paper-scaling N = 5
    with the nominal x100 misreport (a fixed point: more QPs gain nothing). The passing-order search
    fixes it: the best of the first two candidate orders (the guess, then one swap) is below IPOPT's
    result from the guess (0.8 % below, measured)."""
    problem = scenarios.get("paper-scaling", n_agents=5)
    lam = as_report_multipliers(scenarios.nominal_multipliers(5), 5)
    weights = [reported_weights(a, lam[i]) for i, a in enumerate(problem.agents)]
    cache = planners.MechanismCache()
    ipopt = solve_stage1(problem, weights, sampled_only("ipopt"), cache)
    assert ipopt.record.success, ipopt.record
    results = [
        solve_stage1(problem, weights, sampled_only("scp"), cache, TrajectorySet(*initial_guess(problem, order)))
        for order in candidate_orders(problem, 2)
    ]
    assert all(r.record.success for r in results), [r.record for r in results]
    assert results[0].objective > ipopt.objective * 1.05  # the guess alone: the known 10 % gap is still there
    best = min(results, key=lambda r: r.objective)
    stage1_feasible(problem, best)
    assert best.objective <= ipopt.objective * (1 + 1e-5), (best.objective, ipopt.objective)
