"""The retries of the corridor and joint QPs (planners.solvers.retries.with_fallbacks): PIQP at the
tight relative tolerance (default floor, then the floor 1e-8), PIQP at its usual tolerance, at the
floor, with the equality rows condensed in its KKT matrix, then IPOPT.

The rule on stand-in solves first; then in the real pipeline, where each retry is made necessary on
purpose (the attempts before it are built with a 2-iteration limit, so they really stall on every
machine), not by waiting for a QP that happens to stall on one CPU."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

import planners
from planners.corridors.corridor_qp import CorridorQP
from planners.corridors.joint_qp import JointCorridorQP
from planners.corridors.screened_joint_qp import ScreenedJointQP
from planners.corridors.screened_qp import ScreenedCorridorQP
from planners.results import SolveRecord
from planners.solvers.retries import with_fallbacks
from planners.solvers.settings import (
    CORRIDOR_QP_CHAIN,
    JOINT_QP_CHAIN,
    PIQP,
    PIQP_CONDENSED,
    PIQP_FLOOR,
    PIQP_TIGHT,
    PIQP_TIGHT_FLOOR,
    PIQP_TIGHT_JOINT,
    QP_PROFILES,
)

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


def stalled_until(chain: tuple[str, ...], k: int) -> dict[str, bool]:
    """The attempts of ``chain`` before the ``k``-th fail, the rest succeed."""
    return {name: i >= k for i, name in enumerate(chain)}


def test_the_chains_in_order():
    """Tight before usual, the default floor before the higher one, IPOPT last; the tight attempts of a
    corridor QP capped below the QP's limit, the joint QP's not."""
    assert PIQP_CHAIN == (PIQP_TIGHT.name, PIQP_TIGHT_FLOOR.name, PIQP.name, FLOOR, CONDENSED, "ipopt")
    assert JOINT_QP_CHAIN["piqp"] == (PIQP_TIGHT_JOINT.name, FLOOR, "ipopt")
    for name in PIQP_CHAIN[:2]:
        settings = QP_PROFILES[name].piqp_settings(1000)
        assert settings["eps_rel"] < QP_PROFILES[PIQP.name].piqp_settings(1000)["eps_rel"]
        assert settings["max_iter"] < 1000 and QP_PROFILES[name].piqp_settings(3)["max_iter"] == 3
    assert PIQP_TIGHT_JOINT.piqp_settings(1000)["max_iter"] == 1000


def test_success_needs_no_fallback():
    calls = []
    result = with_fallbacks(PIQP_CHAIN, solver(stalled_until(PIQP_CHAIN, 0), calls))
    assert calls == [PIQP_CHAIN[0]] and result.record.return_status == "solved"


@pytest.mark.parametrize("k", range(1, len(PIQP_CHAIN) - 1))
def test_a_failed_attempt_is_retried_with_the_next_profile(k):
    """The first ``k`` attempts stall: the ``k``-th solves, its record names every attempt (the latest
    first) and its seconds are their sum."""
    calls = []
    result = with_fallbacks(PIQP_CHAIN, solver(stalled_until(PIQP_CHAIN, k), calls))
    assert calls == list(PIQP_CHAIN[: k + 1]) and result.record.success
    attempts = " after ".join(f"{b} (max iterations reached)" for b in reversed(PIQP_CHAIN[:k]))
    assert result.record.return_status == f"{PIQP_CHAIN[k]} after {attempts}: solved"
    assert result.record.seconds == pytest.approx(0.5 * (k + 1))


@pytest.mark.parametrize("ipopt_ok", [True, False])
def test_then_with_ipopt_and_says_so(ipopt_ok):
    calls = []
    outcomes = {**stalled_until(PIQP_CHAIN, len(PIQP_CHAIN)), "ipopt": ipopt_ok}
    result = with_fallbacks(PIQP_CHAIN, solver(outcomes, calls))
    assert calls == list(PIQP_CHAIN)
    assert result.record.success is ipopt_ok
    assert result.record.return_status.startswith(
        f"ipopt after {CONDENSED} (max iterations reached) after {FLOOR} (max iterations reached) "
        f"after piqp (max iterations reached) after {PIQP_TIGHT_FLOOR.name} (max iterations reached) "
        f"after {PIQP_TIGHT.name} (max iterations reached): "
    )
    assert result.record.seconds == pytest.approx(0.5 * len(PIQP_CHAIN))


def test_explicit_retries_and_the_ipopt_backend():
    calls = []
    result = with_fallbacks(("piqp", "ipopt"), solver({"piqp": False, "ipopt": True}, calls))
    assert calls == ["piqp", "ipopt"] and result.record.return_status.startswith("ipopt after piqp (")
    calls = []
    result = with_fallbacks(CORRIDOR_QP_CHAIN["ipopt"], solver({"ipopt": False}, calls))
    assert calls == ["ipopt"] and not result.record.success and CORRIDOR_QP_CHAIN["ipopt"] == ("ipopt",)


# -- the retries in the real pipeline, each produced on purpose -------------------------------------------
#: the iteration limit that makes a PIQP solve of these QPs stall for certain (they need 10-30)
STALL = 2
#: the corridor QPs of a P1 run: Stage 2, the final re-solve and the execution
CORRIDOR_STAGES = ("stage2", "final", "execution")


class StallingCache(planners.MechanismCache):
    """A solver cache whose corridor and joint QPs of the ``stalled`` backends are built with an
    iteration limit of :data:`STALL`: those solves really run (PIQP or IPOPT) and really stop at
    their limit, and the pipeline's retries take over. The other backends keep the run's limit."""

    def __init__(self, stalled: tuple[str, ...]) -> None:
        super().__init__()
        self.stalled = frozenset(stalled)

    def solver(self, kind, shape):
        if kind in (CorridorQP, JointCorridorQP) and shape.profile in self.stalled:
            shape = replace(shape, max_iter=STALL)
        if kind is ScreenedCorridorQP and shape.corridor.profile in self.stalled:
            shape = replace(shape, corridor=replace(shape.corridor, max_iter=STALL))
        if kind is ScreenedJointQP and shape.joint.profile in self.stalled:
            shape = replace(shape, joint=replace(shape.joint, max_iter=STALL))
        return super().solver(kind, shape)


@pytest.fixture(scope="module")
def unretried():
    """compact(2) with the nominal misreport under P1 and P5, every QP solved by PIQP at its first attempt."""
    from planners import scenarios

    problem = scenarios.get("compact", n_agents=2)
    runs = {v: planners.run(problem, [1.0, 100.0], v, cache=planners.MechanismCache()) for v in ("P1", "P5")}
    for outcome in runs.values():
        assert outcome.ok and not any(" after " in r.return_status for r in outcome.solver_records)
    return problem, runs


def assert_same_allocation(outcome, reference) -> None:
    """Another backend solved the same convex QPs: the same run to the QP tolerance."""
    assert outcome.ok and outcome.safe, outcome.message
    np.testing.assert_allclose(outcome.reported_cost, reference.reported_cost, rtol=1e-6)
    np.testing.assert_allclose(outcome.true_cost, reference.true_cost, rtol=1e-6)
    # where the cost is flat along a contact the positions are only weakly set: 1.5 mm here
    assert np.abs(outcome.states[..., :2] - reference.states[..., :2]).max() < 1e-2  # m
    assert outcome.central_calls == reference.central_calls


@pytest.mark.parametrize("k", range(1, len(PIQP_CHAIN)), ids=PIQP_CHAIN[1:])
def test_a_stalled_corridor_qp_is_solved_by_the_next_retry(unretried, k):
    """Every corridor QP of a run (Stage 2, final re-solve, execution) stalls to its iteration limit
    with the ``stalled`` PIQP settings; the first retry not stalled solves each of them, its record
    names every attempt, and the run is the unretried one to the QP tolerance."""
    problem, runs = unretried
    stalled, solved_by = PIQP_CHAIN[:k], PIQP_CHAIN[k]
    outcome = planners.run(problem, [1.0, 100.0], "P1", cache=StallingCache(stalled))
    attempts = " after ".join(f"{b} (max iterations reached)" for b in reversed(stalled))
    records = [r for r in outcome.solver_records if r.stage in CORRIDOR_STAGES]
    assert {r.stage for r in records} == set(CORRIDOR_STAGES)
    for record in records:
        assert record.return_status.startswith(f"{solved_by} after {attempts}: "), record
        assert record.success
    assert_same_allocation(outcome, runs["P1"])


@pytest.mark.parametrize("k", [1, 2], ids=JOINT_QP_CHAIN["piqp"][1:])
def test_a_stalled_joint_qp_is_solved_by_the_next_retry(unretried, k):
    """P5's joint QP has PIQP's floor from the start: a stalled tight attempt goes to the usual
    tolerance at the floor, and that one stalled too to IPOPT."""
    problem, runs = unretried
    chain = JOINT_QP_CHAIN["piqp"]
    outcome = planners.run(problem, [1.0, 100.0], "P5", cache=StallingCache(chain[:k]))
    attempts = " after ".join(f"{b} (max iterations reached)" for b in reversed(chain[:k]))
    joint = [r for r in outcome.solver_records if r.stage == "joint"]
    assert joint and all(r.return_status.startswith(f"{chain[k]} after {attempts}: ") for r in joint)
    assert_same_allocation(outcome, runs["P5"])


def test_every_retry_stalled_is_corridor_failed(unretried):
    """With IPOPT stalled too, the retries run out: the documented status, not an exception."""
    problem, _ = unretried
    outcome = planners.run(problem, [1.0, 100.0], "P1", cache=StallingCache(PIQP_CHAIN))
    assert outcome.status is planners.Status.CORRIDOR_FAILED
    assert "ipopt after piqp_condensed (max iterations reached) after piqp_floor" in outcome.message


def test_the_bench_case_that_stalled_ends_without_ipopt():
    """Where the retries were found: beside a x100 report on paper-scaling N = 5, PIQP at its default
    floor stalled to the iteration limit on the misreporter's Stage-2 QP on the machine of the
    measurement (an Intel Xeon with AVX-512; a CPU without AVX-512 solves it at the first attempt).
    Whichever attempt solves it, no corridor QP of the run needs IPOPT."""
    from aam_vcg_env.benchmark import bench_multipliers, bench_problem

    outcome = planners.run(bench_problem(5), bench_multipliers(5), "P1")
    assert outcome.ok, outcome.message
    stage2 = [r for r in outcome.solver_records if r.stage == "stage2"]
    assert len(stage2) == 5 and all(r.success for r in stage2)
    assert not any(r.return_status.startswith("ipopt") for r in outcome.solver_records)
    assert np.isfinite(outcome.social_valuation)
