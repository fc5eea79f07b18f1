"""Candidate passing orders (planners.stage1.passing_orders), ordered starts and the order search."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.stage1.initial_guess import bottleneck_point, initial_guess
from planners.stage1.passing_orders import (
    MAX_ALL_AGENTS,
    candidate_orders,
    induced_orders,
    landing_order,
    rank_permutations,
    retry_orders,
)

COMPACT3 = scenarios.get("compact", n_agents=3)
NOMINAL = scenarios.get("paper-nominal")


def inversions(perm) -> int:
    return sum(1 for a, b in itertools.combinations(perm, 2) if a > b)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_rank_permutations_cover_every_order_by_ascending_swaps(n):
    perms = list(rank_permutations(n))
    assert sorted(perms) == sorted(itertools.permutations(range(n)))
    counts = [inversions(p) for p in perms]
    assert counts == sorted(counts)
    for d in set(counts):  # lexicographic within one swap count
        level = [p for p in perms if inversions(p) == d]
        assert level == sorted(level)


def test_candidate_sets():
    assert candidate_orders(NOMINAL, "guess") == (None,)
    assert landing_order(NOMINAL) == (2, 1, 0)  # landing steps 220, 200, 180
    every = candidate_orders(NOMINAL, "all")
    assert len(every) == 6 == len(set(every)) and every[0] == (2, 1, 0)
    assert candidate_orders(NOMINAL, 3) == every[:3]
    # one swap from the landing order first
    assert all(inversions([(2, 1, 0).index(a) for a in order]) == 1 for order in every[1:3])
    assert candidate_orders(NOMINAL, 100) == every  # K is capped at N!
    assert len(candidate_orders(scenarios.get("paper-scaling", n_agents=10), 7)) == 7


@pytest.mark.parametrize("setting", [0, -1, "some", 2.5, True, "6"])
def test_bad_settings_name_the_field(setting):
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.run(COMPACT3, [1, 1, 1], "P4", stage1_orders=setting)
    assert excinfo.value.field == "stage1_orders"


def test_all_is_refused_where_it_would_enumerate_too_much():
    big = scenarios.get("paper-scaling", n_agents=MAX_ALL_AGENTS + 1)
    with pytest.raises(planners.ValidationError) as excinfo:
        candidate_orders(big, "all")
    assert excinfo.value.field == "stage1_orders" and "N!" in excinfo.value.reason


def test_induced_orders_renumber_and_drop_duplicates():
    orders = ((2, 1, 0), (2, 0, 1), (1, 2, 0), (0, 2, 1))
    assert induced_orders(orders, 2) == ((1, 0), (0, 1))
    assert induced_orders(orders, 0) == ((1, 0), (0, 1))
    assert induced_orders((None,), 1) == (None,)
    assert retry_orders(COMPACT3.without(0), ((1, 0),)) == ((0, 1),)


@pytest.mark.parametrize("problem", [NOMINAL, COMPACT3], ids=["nominal", "compact3"])
def test_an_ordered_start_passes_the_bottleneck_in_that_order(problem):
    b = bottleneck_point(problem)
    # the landing order's start is the documented guess (K = 1 runs what "guess" runs)
    for a, b_ in zip(initial_guess(problem, landing_order(problem)), initial_guess(problem), strict=True):
        assert np.array_equal(a, b_)
    for order in candidate_orders(problem, "all")[1:]:
        states, _ = initial_guess(problem, order)
        closest = [int(np.argmin(np.linalg.norm(s[:, :2] - b, axis=1))) for s in states]
        # the step each agent comes closest to the bottleneck, in the order asked for
        assert [closest[a] for a in order] == sorted(closest[a] for a in order), (order, closest)
        assert len(set(closest)) == len(closest)


def test_the_search_keeps_the_lowest_reported_social_cost():
    lam = [1, 1, 100]
    runs = {s: planners.run(COMPACT3, lam, "P1", stage1_orders=s) for s in ("guess", 1, "all")}
    assert all(o.ok for o in runs.values())
    cost = {s: float(np.sum(o.reported_cost)) for s, o in runs.items()}
    # K = 1 is the documented guess; "all" contains it, so the search never ends above it
    assert cost[1] == cost["guess"] and cost["all"] <= cost["guess"]
    assert runs["all"].allocation.candidates == 6 and runs["guess"].allocation.candidates == 1
    assert runs["guess"].to_dict()["stage1_order"] is None
    assert tuple(runs["all"].to_dict()["stage1_order"]) in candidate_orders(COMPACT3, "all")
    # each candidate ran the whole pipeline: N + 2 calls per candidate
    assert runs["all"].central_calls == 6 * (3 + 2)


@pytest.mark.parametrize("setting", ["guess", 2, "all"])
@pytest.mark.parametrize("variant", ["P4", "P6"])
def test_the_pivot_ignores_the_agents_own_report(setting, variant):
    """Agent i's pivot is bit-for-bit the same whatever i reports, with every order setting."""
    base = planners.run(COMPACT3, [1, 1, 1], variant, stage1_orders=setting)
    assert base.ok
    for agent, lam in ((0, 100.0), (2, 0.1)):
        multipliers = [1.0, 1.0, 1.0]
        multipliers[agent] = lam
        other = planners.run(COMPACT3, multipliers, variant, stage1_orders=setting)
        assert other.ok
        assert other.pivot_cost[agent] == base.pivot_cost[agent]
        assert other.reported_cost[agent] != base.reported_cost[agent]  # the report did change something
