"""The lifted Stage 1 (the SCP's coarse phase, then IPOPT on the lifted NLP): it ends at a KKT point
of the lifted NLP over every item, no higher than the SCP, and IPOPT started cold there cannot
lower it; its pieces (the lifted NLP's numbers, the KKT residual, the coarse hook, the fallback)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.geometry.bezier import bezier_control_points, hull_distance
from planners.geometry.margins import separation_distance
from planners.problem import as_report_multipliers, reported_weights
from planners.results import TrajectorySet
from planners.solvers.settings import LiftedSettings
from planners.stage1 import fine
from planners.stage1.fine import CentralLifted, lifted_reference
from planners.stage1.initial_guess import initial_guess
from planners.stage1.lifted import LiftedNLP, LiftedPoint, kkt_residual, solve_lifted_ipopt
from planners.stage1.nlp import CentralShape, total_cost
from planners.stage1.scp import CentralSCP
from planners.stage1.solve import solve_stage1

#: how far the lifted Stage 1 may end above the SCP, and IPOPT below it (relative)
QUALITY = 1e-7


def bench_case(n_agents: int):
    """``paper-scaling`` (``paper-nominal`` at N = 3) with the last agent reporting x100."""
    problem = scenarios.get("paper-nominal") if n_agents == 3 else scenarios.paper_scaling(n_agents)
    lam = as_report_multipliers([1.0] * (n_agents - 1) + [scenarios.NOMINAL_MISREPORT], n_agents)
    weights = [reported_weights(a, lam[i]) for i, a in enumerate(problem.agents)]
    dims = (problem.n_agents, problem.horizon, len(problem.obstacles), problem.dynamics.dt)
    return problem, weights, CentralShape(*dims, inter_sample=True)


@pytest.fixture(scope="module")
def nominal():
    problem, weights, shape = bench_case(3)
    guess = TrajectorySet(*initial_guess(problem))
    solver = CentralLifted(shape)
    return problem, weights, shape, guess, solver, solver.solve(problem, weights, guess)


def certified_separation(problem, states: np.ndarray) -> float:
    """The least convex-hull distance over every pair and interval, minus ``2r + delta``."""
    ctrl = bezier_control_points(states, problem.dynamics.dt)
    iu, ju = np.triu_indices(problem.n_agents, k=1)
    return float(hull_distance(ctrl[ju] - ctrl[iu]).min()) - separation_distance(problem)


def test_nominal_ends_at_a_kkt_point_not_above_the_scp(nominal):
    problem, weights, shape, guess, solver, result = nominal
    assert result.record.success and result.record.return_status.startswith("converged"), result.record
    report = solver.last_report
    assert report.kkt <= solver.settings.kkt_tol
    assert report.margin >= -solver.settings.certify_tol  # every item, not only the screened ones
    assert certified_separation(problem, result.trajectories.states) >= -solver.settings.certify_tol
    scp = CentralSCP(shape).solve(problem, weights, guess)
    assert scp.record.success
    assert result.objective <= scp.objective * (1 + QUALITY), (result.objective, scp.objective)


@pytest.mark.parametrize("n_agents", [3, pytest.param(5, marks=pytest.mark.slow)])
def test_ipopt_started_cold_at_the_solution_does_not_lower_it(n_agents, nominal):
    if n_agents == 3:
        problem, weights, shape, _, _, result = nominal
    else:
        problem, weights, shape = bench_case(n_agents)
        result = CentralLifted(shape).solve(problem, weights, TrajectorySet(*initial_guess(problem)))
        assert result.record.return_status.startswith("converged"), result.record
    objective, solution = lifted_reference(problem, weights, result.trajectories, shape)
    assert solution.success, solution.status
    assert objective >= result.objective * (1 - QUALITY), (objective, result.objective)


def test_the_lifted_nlp_carries_the_scp_rows(nominal):
    """``Q_k^m(z)`` of the lifted NLP are the SCP rows' relative control points, and its rows with
    the best directions are the SCP's margins."""
    problem, weights, shape, guess, solver, result = nominal
    rows = solver.rows
    z = solver.layout.pack(result.trajectories.states, result.trajectories.controls)
    required = rows.required(problem)
    items = np.arange(0, rows.size, 7)
    scp = CentralSCP(shape)
    data = scp.solve(problem, weights, guess, coarse_only=True) and scp.coarse_end.data
    nlp = LiftedNLP.build(rows, problem, data, items, required)
    relative = rows.relative(problem, z)
    np.testing.assert_allclose(nlp.relative(z), relative[items], atol=1e-12)
    n = rows.directions(relative)[items]
    np.testing.assert_allclose(
        np.einsum("kmc,kc->km", nlp.relative(z), n).min(axis=1) - nlp.required,
        rows.margins(relative, rows.directions(relative), required)[items],
        atol=1e-12,
    )


@pytest.fixture(scope="module")
def coarse_nlp(nominal):
    """The nominal allocation's first lifted NLP and its start, at the SCP's coarse end."""
    problem, weights, shape, guess, solver, _ = nominal
    scp = CentralSCP(shape)
    scp.solve(problem, weights, guess, coarse_only=True)
    required = solver.rows.required(problem)
    items, start = solver.start(problem, scp.coarse_end, required)
    return LiftedNLP.build(solver.rows, problem, scp.coarse_end.data, items, required), items, start


def test_the_kkt_residual_sees_a_moved_point_and_unbalanced_forces(nominal, coarse_nlp):
    solver = nominal[4]
    nlp, items, start = coarse_nlp
    # the coarse end is not a KKT point of the lifted NLP: its QP was solved to 1e-5, and the forces of
    # its edge contacts need not act along the directions
    assert kkt_residual(nlp, start) > 1e-4
    # a point with zero multipliers is stationary only where the cost gradient vanishes
    K, M = len(items), solver.rows.rows_per_item
    bare = LiftedPoint(start.z, start.n, np.zeros((K, M)), np.zeros(K))
    assert kkt_residual(nlp, bare) >= 0.5


def test_a_carried_hessian_perturbation_reaches_the_same_point(coarse_nlp):
    """With the extra variable of ``build_ipopt(carry_perturbation=True)`` IPOPT finds the Hessian
    degenerate in its first three iterations and perturbs it on every iteration after them, where
    the plain NLP needs no perturbation on most iterations; both end at the same point."""
    nlp, _, start = coarse_nlp
    assert len(nlp.q) + 2 * nlp.n_items < LiftedSettings().carry_perturbation_from  # the default: plain
    plain = solve_lifted_ipopt(nlp, start, LiftedSettings())
    carried = solve_lifted_ipopt(nlp, start, LiftedSettings(carry_perturbation_from=0))
    assert plain.success and carried.success, (plain.status, carried.status)
    assert plain.perturbed_iterations < plain.iterations / 2, (plain.perturbed_iterations, plain.iterations)
    assert carried.perturbed_iterations >= carried.iterations - 3, (carried.perturbed_iterations, carried.iterations)
    assert carried.point.z.shape == plain.point.z.shape and carried.point.n.shape == plain.point.n.shape
    assert abs(nlp.objective(carried.point.z) - nlp.objective(plain.point.z)) <= 1e-9 * abs(
        nlp.objective(plain.point.z)
    )
    assert kkt_residual(nlp, carried.point) <= LiftedSettings().kkt_tol


def test_the_retained_heap_changes_no_iterate(coarse_nlp):
    """Where MUMPS's workspace comes from (:func:`planners.solvers.heap.retained_heap`) changes
    nothing IPOPT computes: the same iterations and the same point, bit for bit."""
    nlp, _, start = coarse_nlp
    mapped = solve_lifted_ipopt(nlp, start, LiftedSettings(retain_heap=False))
    retained = solve_lifted_ipopt(nlp, start, LiftedSettings(retain_heap=True))
    assert mapped.success, mapped.status
    assert (retained.status, retained.iterations) == (mapped.status, mapped.iterations)
    for field in ("z", "n", "lam", "sigma", "y", "w"):
        assert np.array_equal(getattr(retained.point, field), getattr(mapped.point, field)), field


def test_coarse_only_stops_where_the_fine_phase_starts():
    problem, weights, shape = bench_case(3)
    guess = TrajectorySet(*initial_guess(problem))
    scp = CentralSCP(shape)
    coarse = scp.solve(problem, weights, guess, coarse_only=True)
    assert coarse.record.success and coarse.record.return_status == "coarse_finished"
    end = scp.coarse_end
    assert end is not None and len(end.items) and len(end.duals) == len(end.items) * scp.rows.rows_per_item
    full = scp.solve(problem, weights, guess)
    assert scp.coarse_end is None  # a full solve leaves no coarse end behind
    assert full.record.iterations > coarse.record.iterations


def test_a_failed_lifted_phase_falls_back_to_the_scp():
    problem = scenarios.get("compact", n_agents=2)
    weights = [reported_weights(a, (1.0, 1.0)) for a in problem.agents]
    dims = (problem.n_agents, problem.horizon, len(problem.obstacles), problem.dynamics.dt)
    shape = CentralShape(*dims, inter_sample=True)
    guess = TrajectorySet(*initial_guess(problem))
    result = CentralLifted(shape, LiftedSettings(max_iterations=1)).solve(problem, weights, guess)
    scp = CentralSCP(shape).solve(problem, weights, guess)
    assert result.record.success and result.record.return_status.startswith("scp after lifted"), result.record
    np.testing.assert_array_equal(result.trajectories.states, scp.trajectories.states)


def test_a_failed_restart_solves_again_from_the_coarse_end(monkeypatch):
    """Step 4 of :mod:`planners.stage1.fine`: the restart (the second solve; the screen at 0 m and
    adding the items within 1 m make one on the nominal case) reports failure, so the next solve
    starts at the coarse end and carries every item of the failed one; the lifted phase then ends
    certified."""
    problem, weights, shape = bench_case(3)
    calls = []

    def failing_restart(nlp, start, settings=None, options=None, stall=False):
        calls.append((nlp.items.copy(), start.z.copy()))
        solution = solve_lifted_ipopt(nlp, start, settings, options, stall)
        return replace(solution, status="Infeasible_Problem_Detected") if len(calls) == 2 else solution

    monkeypatch.setattr(fine, "solve_lifted_ipopt", failing_restart)
    solver = CentralLifted(shape, LiftedSettings(screen_margin=0.0, add_margin=1.0))
    result = solver.solve(problem, weights, TrajectorySet(*initial_guess(problem)))
    report = solver.last_report
    assert result.record.return_status.startswith("converged") and "1 from the coarse end again" in (
        result.record.return_status
    ), result.record
    assert report.returns == 1 and report.solves == len(calls) >= 3
    (first_items, coarse_z), (failed_items, failed_z), (third_items, third_z) = calls[:3]
    assert not np.array_equal(failed_z, coarse_z)  # the restart started at the first solution
    np.testing.assert_array_equal(third_z, coarse_z)  # the solve after it at the coarse end
    assert np.isin(failed_items, third_items).all() and len(failed_items) > len(first_items)
    assert report.kkt <= solver.settings.kkt_tol and report.margin >= -solver.settings.certify_tol


def test_the_option_runs_the_mechanism():
    problem = scenarios.get("compact", n_agents=3)
    outcome = planners.run(problem, [1, 1, 100], "P4", stage1_solver="lifted")
    assert outcome.status == "ok", outcome.message
    records = [r for r in outcome.solver_records if r.stage == "stage1"]
    assert records and all(r.return_status.startswith("converged (") for r in records)


@pytest.mark.parametrize("inter_sample", [False, True])
def test_solve_stage1_dispatches_the_lifted_solver(inter_sample):
    problem = scenarios.get("compact", n_agents=3)
    weights = [reported_weights(a, (1.0, 1.0)) for a in problem.agents]
    options = planners.MechanismOptions(stage1_solver="lifted", inter_sample_safety=inter_sample)
    result = solve_stage1(problem, weights, options, planners.MechanismCache())
    assert result.record.success and "IPOPT iterations" in result.record.return_status, result.record


def test_the_polish_lowers_the_certified_point_or_keeps_it():
    """Step 5 of :mod:`planners.stage1.fine`: one more IPOPT solve from the certified point, kept only
    when it is lower; the report's ``polished`` is that lowering, relative."""
    problem, weights, shape = bench_case(3)
    guess = TrajectorySet(*initial_guess(problem))
    plain_solver, solver = CentralLifted(shape, LiftedSettings(polish=False)), CentralLifted(shape)
    plain, polished = plain_solver.solve(problem, weights, guess), solver.solve(problem, weights, guess)
    assert plain.record.return_status.startswith("converged") and polished.record.return_status.startswith("converged")
    assert plain_solver.last_report.polished == 0.0 and "polish" not in plain.record.return_status
    assert solver.last_report.solves == plain_solver.last_report.solves + 1
    gain = (plain.objective - polished.objective) / abs(plain.objective)
    assert solver.last_report.polished == pytest.approx(gain, rel=1e-6, abs=1e-15)
    assert solver.last_report.polished >= 0.0
    assert solver.last_report.kkt <= solver.settings.kkt_tol
    assert certified_separation(problem, polished.trajectories.states) >= -solver.settings.certify_tol


@pytest.mark.parametrize("ending", ["failed", "uncertified", "higher"])
def test_a_polish_that_fails_is_uncertified_or_higher_is_dropped(monkeypatch, ending):
    """The polish's end replaces the certified point only when IPOPT succeeded, every item is
    certified with a KKT residual within ``kkt_tol``, and its cost is lower: here the polish reports
    failure, ends at its own start (the fine QP's multipliers, which do not balance the directions),
    or ends at a point whose cost (made 1 higher for this test) is not lower."""
    problem, weights, shape = bench_case(3)
    guess = TrajectorySet(*initial_guess(problem))
    plain_solver = CentralLifted(shape, LiftedSettings(polish=False))
    plain = plain_solver.solve(problem, weights, guess)
    polish_call = plain_solver.last_report.solves + 1
    calls = []

    def spoiled_polish(nlp, start, settings=None, options=None, stall=False):
        calls.append(1)
        solution = solve_lifted_ipopt(nlp, start, settings, options, stall)
        if len(calls) < polish_call or ending == "higher":
            return solution
        if ending == "failed":
            return replace(solution, status="Maximum_Iterations_Exceeded")
        return replace(solution, point=start)  # IPOPT "succeeded" where it started

    def cost_elsewhere_higher(problem, weights, trajectories):
        moved = not np.array_equal(trajectories.states, plain.trajectories.states)
        return total_cost(problem, weights, trajectories) + (1.0 if moved else 0.0)

    monkeypatch.setattr(fine, "solve_lifted_ipopt", spoiled_polish)
    if ending == "higher":
        monkeypatch.setattr(fine, "total_cost", cost_elsewhere_higher)
    solver = CentralLifted(shape)
    result = solver.solve(problem, weights, guess)
    assert len(calls) == polish_call
    np.testing.assert_array_equal(result.trajectories.states, plain.trajectories.states)
    assert result.objective == plain.objective and solver.last_report.polished == 0.0
    assert solver.last_report.solves == polish_call and result.record.return_status.startswith("converged")
