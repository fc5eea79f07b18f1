"""The IPOPT fallback of the corridor and joint QPs (planners.allocation.with_ipopt_fallback)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from planners.allocation import with_ipopt_fallback
from planners.results import SolveRecord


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
    result = with_ipopt_fallback("piqp", solver({"piqp": True, "ipopt": True}, calls))
    assert calls == ["piqp"] and result.record.return_status == "solved"


@pytest.mark.parametrize("ipopt_ok", [True, False])
def test_failed_qp_is_retried_with_ipopt_and_says_so(ipopt_ok):
    calls = []
    result = with_ipopt_fallback("piqp", solver({"piqp": False, "ipopt": ipopt_ok}, calls))
    assert calls == ["piqp", "ipopt"]
    assert result.record.success is ipopt_ok
    assert result.record.return_status.startswith("ipopt after piqp (max iterations reached): ")
    assert result.record.seconds == pytest.approx(1.0)


def test_ipopt_backend_is_not_retried():
    calls = []
    result = with_ipopt_fallback("ipopt", solver({"ipopt": False}, calls))
    assert calls == ["ipopt"] and not result.record.success
