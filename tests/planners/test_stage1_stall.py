"""The lifted phase's stall rule (step 3b of :mod:`planners.stage1.fine`): :class:`StallStop`
stops a solve whose point has settled while its KKT residual crawls, and the lifted phase restarts
it from that point; paper-scaling N = 5's problem without agent 0, which has a singular tail on
some CPUs, ends certified within 400 IPOPT iterations on any."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_stage1_lifted import QUALITY, bench_case

from planners.results import TrajectorySet
from planners.solvers.settings import LiftedSettings
from planners.stage1 import fine
from planners.stage1.fine import CentralLifted, lifted_reference
from planners.stage1.initial_guess import initial_guess
from planners.stage1.lifted import solve_lifted_ipopt
from planners.stage1.nlp import CentralShape
from planners.stage1.scp import CentralSCP
from planners.stage1.stall import StallStop


def stalling_first_solve(calls: list):
    """``solve_lifted_ipopt`` whose first solve is cut at 8 IPOPT iterations and reported as stalled;
    each call appends ``(items, start z, end z, stall)`` to ``calls``."""

    def solve(nlp, start, settings=None, options=None, stall=False):
        cut = replace(settings, max_iterations=8) if not calls else settings
        solution = solve_lifted_ipopt(nlp, start, cut, options, stall)
        calls.append((nlp.items.copy(), start.z.copy(), solution.point.z.copy(), stall))
        return replace(solution, status="User_Requested_Stop") if len(calls) == 1 else solution

    return solve


def test_the_stall_stop_stops_a_settled_feasible_slow_solve_only():
    """:class:`StallStop` asks IPOPT to stop once, over the last ``window`` iterations, the objective
    has moved by at most ``tol`` relative, the least KKT residual has not fallen below ``ratio``
    times the least before, and every constraint holds; not while any of the three fails."""
    lbg, ubg = np.array([0.0, -np.inf]), np.array([0.0, 1.0])
    residuals = iter([1.0, 0.5, 0.1, 1e-3, 1e-3, 9.5e-4, 9.5e-4, 9.4e-4, 9.4e-4, 9.4e-4, 9.3e-4])
    stop = StallStop(2, lbg, ubg, lambda x, lam_g, lam_x: next(residuals), 3, 1e-9, 0.9, 1e-9)

    def step(f: float, g: list[float]) -> int:
        return int(stop(np.zeros(2), f, np.array(g), np.zeros(2), np.zeros(2), np.zeros(0)))

    held, violated, c = [0.0, 0.5], [1e-6, 0.5], 8.0 * (1 - 1e-8)
    assert [step(f, held) for f in (10.0, 9.0, 8.0, 8.0, 8.0)] == [0] * 5  # the first window, then moving
    assert step(8.0, held) == 0  # settled, but the least residual fell from 0.1 to 9.5e-4 over the window
    assert [step(c, held) for _ in range(3)] == [0] * 3  # slow now, but 1e-8 relative below 8
    assert step(c, violated) == 0  # settled and slow over the window, but a constraint is off by 1e-6
    assert step(c, held) == 1


def test_a_stalled_solve_restarts_from_its_point(monkeypatch):
    """Step 3b of :mod:`planners.stage1.fine`: the first solve (cut at 8 IPOPT iterations here and
    reported as stalled) is restarted at its end with the fine QP's items and multipliers there,
    carrying its own items, and the lifted phase ends certified where it ends without the stall."""
    problem, weights, shape = bench_case(3)
    guess = TrajectorySet(*initial_guess(problem))
    plain = CentralLifted(shape).solve(problem, weights, guess)
    calls = []
    monkeypatch.setattr(fine, "solve_lifted_ipopt", stalling_first_solve(calls))
    solver = CentralLifted(shape)
    result = solver.solve(problem, weights, guess)
    report = solver.last_report
    assert report.stalls == 1 and "(1 stalled)" in result.record.return_status, result.record
    (first_items, _, first_end, _), (second_items, second_start, _, _) = calls[:2]
    np.testing.assert_array_equal(second_start, first_end)  # the restart starts at the stalled point
    assert np.isin(first_items, second_items).all()
    assert report.kkt <= solver.settings.kkt_tol and report.margin >= -solver.settings.certify_tol
    assert abs(result.objective - plain.objective) <= QUALITY * abs(plain.objective)


def test_a_stalled_solve_without_a_fine_qp_goes_on_to_its_own_end(monkeypatch):
    """When the fine QP at the stalled point does not solve, the solve goes on from that point with
    IPOPT's own multipliers and the same items, this time without the stall rule."""
    problem, weights, shape = bench_case(3)
    calls = []
    real_fine_qp_at = CentralSCP.fine_qp_at

    def unsolved_fine_qp_at(self, *args):
        end = real_fine_qp_at(self, *args)
        first = len(calls) == 1
        return replace(end, solution=replace(end.solution, status="max_iter_reached")) if first else end

    monkeypatch.setattr(fine, "solve_lifted_ipopt", stalling_first_solve(calls))
    monkeypatch.setattr(CentralSCP, "fine_qp_at", unsolved_fine_qp_at)
    solver = CentralLifted(shape)
    result = solver.solve(problem, weights, TrajectorySet(*initial_guess(problem)))
    (first_items, _, first_end, first_stall), (second_items, second_start, _, second_stall) = calls[:2]
    assert first_stall and not second_stall
    np.testing.assert_array_equal(second_start, first_end)
    np.testing.assert_array_equal(second_items, first_items)
    assert solver.last_report.stalls == 1 and result.record.return_status.startswith("converged"), result.record


def test_the_last_solve_the_restart_limit_allows_runs_to_its_own_end(monkeypatch):
    """With ``max_restarts=1`` the solve after a stalled one is the last the limit allows: it runs
    without the stall rule (a stall there could only end the lifted phase uncertified)."""
    problem, weights, shape = bench_case(3)
    calls = []
    monkeypatch.setattr(fine, "solve_lifted_ipopt", stalling_first_solve(calls))
    solver = CentralLifted(shape, LiftedSettings(max_restarts=1))
    result = solver.solve(problem, weights, TrajectorySet(*initial_guess(problem)))
    assert [call[3] for call in calls[:2]] == [True, False] and solver.last_report.stalls == 1
    assert result.record.return_status.startswith("converged"), result.record


@pytest.mark.slow
def test_the_singular_tail_case_ends_certified_within_400_iterations():
    """Paper-scaling N = 5 with the x100 report, the problem without agent 0: on an AVX-512 CPU
    IPOPT's first lifted solve settles by iteration ~100 and then spends ~600 more in a singular tail
    (docs/performance.md, "What limits it"); the stall rule stops it there, and the restart ends
    certified at the point the tail reaches (the end without the rule, 914 IPOPT iterations, is 7e-13
    lower). Where IPOPT's path misses the tail (an AMD EPYC with AVX2: 181 iterations in two solves,
    no stall) the same bounds hold, so the test asserts the bounds and not the stall: the rule's own
    decisions are pinned on fixed sequences above, on every CPU."""
    problem, weights, _ = bench_case(5)
    problem, weights = problem.without(0), weights[1:]
    dims = (problem.n_agents, problem.horizon, len(problem.obstacles), problem.dynamics.dt)
    solver = CentralLifted(CentralShape(*dims, inter_sample=True))
    result = solver.solve(problem, weights, TrajectorySet(*initial_guess(problem)))
    report = solver.last_report
    assert report.iterations < 400, result.record
    assert report.kkt <= solver.settings.kkt_tol and report.margin >= -solver.settings.certify_tol
    reference, solution = lifted_reference(problem, weights, result.trajectories, solver.shape)
    assert solution.success and reference >= result.objective - QUALITY * abs(result.objective)
