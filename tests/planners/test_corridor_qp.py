"""planners.corridors.corridor_qp: the fixed-split corridor QP (final re-solve, execution) is the same
problem as the corridor QP with ``mu`` held by equal bounds, written without those variables."""

from __future__ import annotations

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.corridors.corridor_qp import CorridorData, CorridorQP, CorridorShape
from planners.geometry.halfspaces import build_halfspaces


def nominal_case(inter_sample: bool = False):
    problem = scenarios.get("paper-nominal")
    outcome = planners.run(problem, [1.0, 1.0, 1.0], "P1", inter_sample_safety=inter_sample)
    assert outcome.ok
    return problem, outcome


@pytest.mark.parametrize("inter_sample", [False, True])
def test_fixed_split_equals_the_split_held_by_bounds(inter_sample):
    problem, outcome = nominal_case(inter_sample)
    nominal = outcome.allocation.nominal
    halfspaces = build_halfspaces(problem, nominal.positions, nominal.states if inter_sample else None)
    dims = (problem.horizon, problem.n_agents - 1, len(problem.obstacles), problem.dynamics.dt)
    held = CorridorQP(CorridorShape(*dims, inter_sample=inter_sample, fixed_mixing=False))
    fixed = CorridorQP(CorridorShape(*dims, inter_sample=inter_sample, fixed_mixing=True))
    agent, others = 1, [0, 2]
    split = outcome.allocation.mixing[agent, others]
    spec, weights = problem.agents[agent], (problem.agents[agent].Q, problem.agents[agent].Qf, problem.agents[agent].R)
    args = (spec, problem.dynamics, weights, CorridorData.for_agent(halfspaces, agent), split, split)
    guess = (nominal.states[agent], nominal.controls[agent])
    plans = {name: qp.solve("execution", *args, *guess) for name, qp in (("held", held), ("fixed", fixed))}
    for plan in plans.values():
        assert plan.record.success, plan.record
    assert plans["fixed"].cost == pytest.approx(plans["held"].cost, rel=1e-7)
    assert np.abs(plans["fixed"].states - plans["held"].states).max() < 1e-2  # a flat optimum: mm apart
    np.testing.assert_array_equal(plans["fixed"].mixing, split)


def test_fixed_split_needs_equal_bounds():
    problem, outcome = nominal_case()
    nominal = outcome.allocation.nominal
    halfspaces = build_halfspaces(problem, nominal.positions)
    dims = (problem.horizon, problem.n_agents - 1, len(problem.obstacles), problem.dynamics.dt)
    fixed = CorridorQP(CorridorShape(*dims, fixed_mixing=True))
    spec = problem.agents[0]
    low, high = halfspaces.mixing_bounds()
    with pytest.raises(ValueError, match="mixing_low == mixing_high"):
        fixed.solve(
            "final", spec, problem.dynamics, (spec.Q, spec.Qf, spec.R), CorridorData.for_agent(halfspaces, 0),
            low[0, [1, 2]], high[0, [1, 2]], nominal.states[0], nominal.controls[0],
        )  # fmt: skip
