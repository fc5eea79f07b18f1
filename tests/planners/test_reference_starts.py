"""``loo_guess="reference"`` (planners.stage1.reference_starts): the leave-one-out runs start at the
reduced problem's public-reference Stage 1, solved once per scenario; the pivot still ignores
the agent's own report, and a failed reference solve falls back to the cold start exactly."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.cache import MechanismCache
from planners.problem import reference_type
from planners.results import TrajectorySet
from planners.stage1 import reference_starts
from planners.stage1.initial_guess import initial_guess
from planners.stage1.solve import solve_stage1

COMPACT3 = scenarios.get("compact", n_agents=3)


@pytest.fixture
def counted_reference_solves(monkeypatch):
    """Counts the reference Stage-1 solves (the wrapped ``solve_stage1`` of the module)."""
    calls = []

    def counting(*args, **kwargs):
        calls.append(args[0].n_agents)
        return solve_stage1(*args, **kwargs)

    monkeypatch.setattr(reference_starts, "solve_stage1", counting)
    return calls


@pytest.mark.parametrize("setting", ["guess", 2])
def test_the_pivot_ignores_the_agents_own_report(setting):
    cache = MechanismCache()
    base = planners.run(COMPACT3, [1, 1, 1], "P4", cache=cache, loo_guess="reference", stage1_orders=setting)
    assert base.ok, base.message
    for agent, lam in ((0, 100.0), (2, 0.1)):
        multipliers = [1.0, 1.0, 1.0]
        multipliers[agent] = lam
        other = planners.run(COMPACT3, multipliers, "P4", cache=cache, loo_guess="reference", stage1_orders=setting)
        assert other.ok, other.message
        assert other.pivot_cost[agent] == base.pivot_cost[agent]
        assert other.reported_cost[agent] != base.reported_cost[agent]  # the report did change something


def test_the_starts_are_solved_once_per_scenario(counted_reference_solves):
    cache = MechanismCache()
    planners.run(COMPACT3, [1, 1, 100], "P4", cache=cache, loo_guess="reference")
    assert counted_reference_solves == [2, 2, 2]  # one reduced problem per agent
    planners.run(COMPACT3, [3, 0.5, 1], "P4", cache=cache, loo_guess="reference")
    assert len(counted_reference_solves) == 3  # other reports, the same scenario: no new solve
    moved = replace(COMPACT3, agents=(replace(COMPACT3.agents[0], landing_step=COMPACT3.agents[0].landing_step + 1),)
                    + COMPACT3.agents[1:])  # fmt: skip
    planners.run(moved, [1, 1, 1], "P4", cache=cache, loo_guess="reference")
    assert len(counted_reference_solves) == 6  # another scenario: its own starts


def test_the_start_is_the_reduced_problems_reference_stage1():
    options = planners.MechanismOptions(loo_guess="reference")
    reduced = COMPACT3.without(1)
    start = reference_starts.reference_start(reduced, None, options, MechanismCache())
    weights = [reference_type(a) for a in reduced.agents]
    guess = TrajectorySet(*initial_guess(reduced))
    alone = solve_stage1(reduced, weights, options, MechanismCache(), guess)
    assert alone.record.success
    assert np.array_equal(start.states, alone.trajectories.states)
    assert not np.array_equal(start.states, guess.states)


def test_a_failed_reference_solve_starts_cold(monkeypatch):
    def failing(*args, **kwargs):
        result = solve_stage1(*args, **kwargs)
        return replace(result, record=replace(result.record, success=False, return_status="forced failure"))

    monkeypatch.setattr(reference_starts, "solve_stage1", failing)
    reference = planners.run(COMPACT3, [1, 1, 100], "P4", cache=MechanismCache(), loo_guess="reference")
    cold = planners.run(COMPACT3, [1, 1, 100], "P4", cache=MechanismCache(), loo_guess="cold")
    assert reference.ok and cold.ok
    np.testing.assert_array_equal(reference.pivot_cost, cold.pivot_cost)
    np.testing.assert_array_equal(reference.transfer, cold.transfer)


def test_reference_starts_change_the_leave_one_out_start():
    """Not the cold runs under another name: the leave-one-out Stage 1 takes fewer SCP iterations
    from the reference start on paper-nominal (41 against 49 measured, the allocation's 14 in
    both; 2.5x fewer at N = 5), at another point."""
    problem = scenarios.get("paper-nominal")
    lam = scenarios.nominal_multipliers()
    cache = MechanismCache()
    runs = {g: planners.run(problem, lam, "P4", cache=cache, loo_guess=g) for g in ("cold", "reference")}
    assert all(o.ok for o in runs.values())
    iterations = {
        g: sum(r.iterations for r in o.solver_records if r.stage == "stage1") for g, o in runs.items()
    }  # allocation (the same in both) and leave-one-out Stage-1 solves
    assert iterations["reference"] < iterations["cold"], iterations
    assert not np.array_equal(runs["reference"].pivot_cost, runs["cold"].pivot_cost)
    np.testing.assert_array_equal(runs["reference"].states, runs["cold"].states)  # the allocation is not touched


def test_workers_give_identical_numbers_with_reference_starts():
    serial = planners.run(COMPACT3, [1, 1, 100], "P4", loo_guess="reference")
    parallel = planners.run(COMPACT3, [1, 1, 100], "P4", loo_guess="reference", workers=2)
    assert serial.ok and parallel.ok
    np.testing.assert_array_equal(parallel.pivot_cost, serial.pivot_cost)
    np.testing.assert_array_equal(parallel.transfer, serial.transfer)
