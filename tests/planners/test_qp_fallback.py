"""The retries of the corridor and joint QPs (planners.solvers.retries.with_fallbacks): PIQP with the
regularization floor 1e-8, PIQP with the equality rows condensed in its KKT matrix, then IPOPT."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

import planners
from planners.results import SolveRecord
from planners.solvers.retries import with_fallbacks
from planners.solvers.settings import CORRIDOR_QP_CHAIN, PIQP_CONDENSED, PIQP_FLOOR

PIQP_CHAIN = CORRIDOR_QP_CHAIN["piqp"]
FLOOR, CONDENSED = PIQP_FLOOR.name, PIQP_CONDENSED.name


@dataclass(frozen=True)
class Solved:
    record: SolveRecord


def solver(outcomes: dict[str, bool], calls: list[str]):
    def solve(backend: str) -> Solved:
        calls.append(backend)
        ok = outcomes[backend]
        return Solved(SolveRecord("final", ok, "solved" if ok else "max iterations reached", 10, 0.5))

    return solve


def test_success_needs_no_fallback():
    calls = []
    result = with_fallbacks(PIQP_CHAIN, solver({"piqp": True, FLOOR: True, CONDENSED: True, "ipopt": True}, calls))
    assert calls == ["piqp"] and result.record.return_status == "solved"


def test_a_failed_piqp_qp_is_retried_with_the_floor_first():
    calls = []
    result = with_fallbacks(PIQP_CHAIN, solver({"piqp": False, FLOOR: True, CONDENSED: True, "ipopt": True}, calls))
    assert calls == ["piqp", FLOOR] and result.record.success
    assert result.record.return_status == f"{FLOOR} after piqp (max iterations reached): solved"
    assert result.record.seconds == pytest.approx(1.0)


def test_then_with_the_condensed_kkt():
    calls = []
    result = with_fallbacks(PIQP_CHAIN, solver({"piqp": False, FLOOR: False, CONDENSED: True, "ipopt": True}, calls))
    assert calls == ["piqp", FLOOR, CONDENSED] and result.record.success
    assert result.record.return_status == (
        f"{CONDENSED} after {FLOOR} (max iterations reached) after piqp (max iterations reached): solved"
    )
    assert result.record.seconds == pytest.approx(1.5)


@pytest.mark.parametrize("ipopt_ok", [True, False])
def test_then_with_ipopt_and_says_so(ipopt_ok):
    calls = []
    outcomes = {"piqp": False, FLOOR: False, CONDENSED: False, "ipopt": ipopt_ok}
    result = with_fallbacks(PIQP_CHAIN, solver(outcomes, calls))
    assert calls == ["piqp", FLOOR, CONDENSED, "ipopt"]
    assert result.record.success is ipopt_ok
    assert result.record.return_status.startswith(
        f"ipopt after {CONDENSED} (max iterations reached) after {FLOOR} (max iterations reached) "
        "after piqp (max iterations reached): "
    )
    assert result.record.seconds == pytest.approx(2.0)


def test_explicit_retries_and_the_ipopt_backend():
    calls = []
    result = with_fallbacks(("piqp", "ipopt"), solver({"piqp": False, "ipopt": True}, calls))
    assert calls == ["piqp", "ipopt"] and result.record.return_status.startswith("ipopt after piqp (")
    calls = []
    result = with_fallbacks(CORRIDOR_QP_CHAIN["ipopt"], solver({"ipopt": False}, calls))
    assert calls == ["ipopt"] and not result.record.success and CORRIDOR_QP_CHAIN["ipopt"] == ("ipopt",)


def test_the_stalled_stage2_qp_of_scaling_five_solves_with_the_floor():
    """The case the floor is for: beside a x100 report on paper-scaling N = 5, PIQP at its default
    floor stalls to the iteration limit on the misreporter's Stage-2 QP; the retry solves it."""
    from aam_vcg_env.benchmark import bench_multipliers, bench_problem

    problem = bench_problem(5)
    outcome = planners.run(problem, bench_multipliers(5), "P1")
    assert outcome.ok, outcome.message
    stage2 = [r for r in outcome.solver_records if r.stage == "stage2"]
    retried = [r for r in stage2 if "after" in r.return_status]
    assert [r.return_status.split(":")[0] for r in retried] == [f"{FLOOR} after piqp (max iterations reached)"]
    assert retried[0].success and all(r.success for r in stage2)
    assert not any(r.return_status.startswith("ipopt") for r in outcome.solver_records)
    assert np.isfinite(outcome.social_valuation)


def test_the_qp_neither_floor_solves_solves_with_the_condensed_kkt():
    """A case the condensed KKT is for: paper-scaling N = 10 without agent 1 (a leave-one-out run of
    the bench), the x100 misreporter's Stage-2 QP stalls to the iteration limit at both
    regularization floors; the condensed KKT solves it, so no corridor QP of the allocation falls
    back to IPOPT."""
    from aam_vcg_env.benchmark import bench_multipliers, bench_problem
    from planners.mechanism.transfers import leave_one_out
    from planners.problem import as_report_multipliers, reported_weights

    problem = bench_problem(10)
    lam = as_report_multipliers(bench_multipliers(10), 10)
    weights = [reported_weights(a, lam[i]) for i, a in enumerate(problem.agents)]
    options = planners.MechanismOptions().for_variant("P4")
    allocation = leave_one_out(problem, weights, 1, "P4", options, planners.MechanismCache())
    assert allocation.ok, allocation.message
    stage2 = [r for r in allocation.records if r.stage == "stage2"]
    retried = [r for r in stage2 if "after" in r.return_status]
    assert [r.return_status.split(":")[0] for r in retried] == [
        f"{CONDENSED} after {FLOOR} (max iterations reached) after piqp (max iterations reached)"
    ]
    assert all(r.success for r in stage2)
    assert not any(r.return_status.startswith("ipopt") for r in allocation.records)
