"""P6's pruning (planners.mechanism.strategyproof): the relaxed bounds are below every candidate's joint
optimum, and skipping the candidates they rule out leaves the outcome bit for bit as the full
enumeration's."""

from __future__ import annotations

import json

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.cache import MechanismCache
from planners.mechanism import strategyproof
from planners.mechanism.allocation import costs_of, solve_joint_qp
from planners.mechanism.strategyproof import allocate_in_range, reference_range, relaxed_cost_bound
from planners.problem import reported_weights

PROFILES = ([1.0, 1.0, 1.0], [1.0, 4.0, 0.5], [(10.0, 0.1), (1.0, 1.0), (1.0, 1.0)], [100.0, 1.0, 1.0])
#: the outcome JSON keys compared (every number of the run; not the timings or the solver records)
KEYS = ("executed", "mixing", "agents", "social_valuation", "central_calls", "status", "stage1_order")


@pytest.fixture(scope="module")
def compact3():
    return scenarios.get("compact", n_agents=3)


def weights_of(problem: planners.Problem, multipliers) -> list:
    pairs = [m if isinstance(m, tuple) else (m, m) for m in multipliers]
    return [reported_weights(a, lam) for a, lam in zip(problem.agents, pairs, strict=True)]


def test_relaxed_bound_is_below_each_joint_optimum_and_close_to_it(compact3):
    options = planners.MechanismOptions(stage1_orders="all")
    cache = MechanismCache()
    full = reference_range(compact3, options, cache)
    assert len(full.candidates) >= 2
    for multipliers in PROFILES:
        weights = weights_of(compact3, multipliers)
        for problem, ws, candidates in [(compact3, weights, full.candidates)] + [
            (compact3.without(i), weights[:i] + weights[i + 1 :], full.without(i).candidates) for i in range(3)
        ]:
            for candidate in candidates:
                joint = solve_joint_qp(problem, ws, candidate.halfspaces, candidate.nominal, options, cache)
                assert joint.record.success
                optimum = float(costs_of(problem, ws, joint.trajectories).sum())
                bound = relaxed_cost_bound(problem, ws, candidate, options, cache)
                # below it up to the two QPs' tolerance (1e-9 of the normalized costs each): where the
                # relaxation is exact (the agents' widest-corridor plans fit together) they are equal
                assert bound <= optimum * (1 + strategyproof.PRUNE_MARGIN / 10), (multipliers, candidate.order)
                assert bound >= 0.9 * optimum, (multipliers, candidate.order)  # a bound that can prune


def test_bounds_are_solved_once_per_weight_direction(compact3):
    options = planners.MechanismOptions(stage1_orders="all")
    cache = MechanismCache()
    candidate = reference_range(compact3, options, cache).candidates[0]
    first = relaxed_cost_bound(compact3, weights_of(compact3, [1.0, 2.0, 1.0]), candidate, options, cache)
    kept = dict(candidate.bounds)
    scaled = relaxed_cost_bound(compact3, weights_of(compact3, [3.0, 6.0, 3.0]), candidate, options, cache)
    assert candidate.bounds == kept  # the same directions: no new QP
    assert scaled == pytest.approx(3 * first, rel=1e-12)
    relaxed_cost_bound(compact3, weights_of(compact3, [(3.0, 1.0), 2.0, 1.0]), candidate, options, cache)
    assert len(candidate.bounds) == len(kept) + 1  # a new direction for agent 0 only


def test_pruning_leaves_the_outcome_bit_for_bit(compact3, monkeypatch):
    pruned, pruned_outcomes, cache = [], [], MechanismCache()
    for multipliers in PROFILES:
        outcome = planners.run(compact3, multipliers, "P6", cache=cache, stage1_orders="all")
        assert outcome.ok, outcome.message
        pruned.append(outcome.allocation.pruned)
        pruned_outcomes.append(outcome)
    assert max(pruned) >= 1  # the bounds do rule candidates out here
    monkeypatch.setattr(strategyproof, "PRUNE_MARGIN", np.inf)  # every candidate solved
    cache = MechanismCache()
    for multipliers, fast in zip(PROFILES, pruned_outcomes, strict=True):
        full = planners.run(compact3, multipliers, "P6", cache=cache, stage1_orders="all")
        assert full.allocation.pruned == 0
        a, b = fast.to_dict(include_timings=False), full.to_dict(include_timings=False)
        for key in KEYS:
            assert json.dumps(a[key]) == json.dumps(b[key]), (multipliers, key)
        assert np.array_equal(fast.transfer, full.transfer) and np.array_equal(fast.pivot_cost, full.pivot_cost)


def test_a_pivot_prunes_too(compact3):
    options = planners.MechanismOptions(stage1_orders="all")
    cache = MechanismCache()
    weights = weights_of(compact3, [1.0, 1.0, 100.0])
    reduced = reference_range(compact3, options, cache).without(2)
    pivot = allocate_in_range(compact3.without(2), weights[:2], reduced, options, cache, resolve=False)
    assert pivot.ok and pivot.pruned >= 1
    assert pivot.central_calls == len(reduced.candidates)  # the rule's count, pruned or not
    assert len(pivot.records) == len(reduced.candidates) - pivot.pruned  # the QPs actually solved


def test_bounds_are_kept_per_option_the_bound_qp_reads(compact3):
    """The range is shared by runs with other QP options: the paper's unbounded mixing widens the
    corridors, so its bound is lower, and a bound kept for the bounded mixing must not serve it."""
    cache = MechanismCache()
    bounded = planners.MechanismOptions(stage1_orders="all")
    unbounded = planners.MechanismOptions(stage1_orders="all", bounded_mixing=False)
    candidate = reference_range(compact3, bounded, cache).candidates[0]
    assert reference_range(compact3, unbounded, cache).candidates[0] is candidate  # one range for both
    weights = weights_of(compact3, [1.0, 1.0, 1.0])
    tight = relaxed_cost_bound(compact3, weights, candidate, bounded, cache)
    wide = relaxed_cost_bound(compact3, weights, candidate, unbounded, cache)
    assert wide < tight
    assert relaxed_cost_bound(compact3, weights, candidate, bounded, cache) == tight
