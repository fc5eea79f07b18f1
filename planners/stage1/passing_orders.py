"""Candidate passing orders: the combinatorial part of Stage 1, fixed by the scenario alone.

The order in which aircraft pass the bottleneck is the local minimum a Stage-1 start leads to;
SCP from one start keeps it (docs/design.md#passing-orders). A *candidate set* is a list of permutations
``order = (a_0, a_1, ...)`` (``a_0`` passes first) that depends on the problem's public data
only, never on the reports, so every mechanism that searches over it stays report-independent
in what it tries. Option ``stage1_orders`` (:class:`planners.MechanismOptions`):

- ``"guess"``: today's single documented start (:func:`planners.stage1.initial_guess.initial_guess`
  with no order); no search.
- an integer ``K >= 1``: the landing order first (earliest landing step first, ties by index;
  its start is the documented guess itself, so ``K = 1`` runs what ``"guess"`` runs and a larger
  ``K`` never ends above it), then the orders nearest to it: ascending number of pairwise swaps relative to the landing
  order (Kendall tau distance), ties lexicographic in landing ranks. ``K`` is capped at ``N!``.
- ``"all"``: every permutation, in the same sequence (only for ``N <= MAX_ALL_AGENTS``).

A leave-one-out run uses the orders *induced* on the remaining agents (:func:`induced_orders`):
the full problem's candidates with agent ``i`` removed, renumbered, duplicates dropped, the
first occurrence kept. The pivot then stays independent of ``i``'s report.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from itertools import islice

import numpy as np

from planners.errors import ValidationError
from planners.options import check_orders_setting
from planners.problem import Problem
from planners.stage1.initial_guess import bottleneck_point, landing_order

Order = tuple[int, ...]

#: ``"all"`` enumerates ``N!`` orders: 5040 at N = 7 is the most we allow
MAX_ALL_AGENTS = 7
#: extra orders a leave-one-out run tries, after its own candidates, before its pivot fails
RETRY_ORDERS = 3


def rank_permutations(n: int) -> Iterator[Order]:
    """Permutations of ``0..n-1`` by ascending inversion count, lexicographic within a count.

    Level ``d + 1`` is generated from level ``d`` by the adjacent swaps that add one inversion
    (every permutation with ``d + 1`` inversions arises so), so the first ``K`` are produced
    without enumerating ``n!`` of them.
    """
    level = {tuple(range(n))}
    while level:
        yield from sorted(level)
        nxt = set()
        for perm in level:
            for p in range(n - 1):
                if perm[p] < perm[p + 1]:
                    swapped = list(perm)
                    swapped[p], swapped[p + 1] = swapped[p + 1], swapped[p]
                    nxt.add(tuple(swapped))
        level = nxt


def realized_order(problem: Problem, positions: np.ndarray) -> Order:
    """The order in which trajectories ``positions (N, T+1, 2)`` pass the bottleneck point
    (:func:`planners.stage1.initial_guess.bottleneck_point`): by the step of each agent's closest
    approach to it, ties by index."""
    distance = np.linalg.norm(positions - bottleneck_point(problem), axis=-1)
    closest = np.argmin(distance, axis=1)
    return tuple(int(a) for a in np.lexsort((np.arange(problem.n_agents), closest)))


def orders_by_distance(problem: Problem) -> Iterator[Order]:
    """Every order of the agents: the landing order, then by ascending swaps from it."""
    base = landing_order(problem)
    for ranks in rank_permutations(problem.n_agents):
        yield tuple(base[r] for r in ranks)


def nearest_orders(problem: Problem, count: int | None = None) -> tuple[Order, ...]:
    """The first ``count`` candidates (every order when ``None``): landing order, then nearest."""
    total = math.factorial(problem.n_agents) if count is None else min(count, math.factorial(problem.n_agents))
    return tuple(islice(orders_by_distance(problem), total))


def candidate_orders(problem: Problem, setting) -> tuple[Order | None, ...]:
    """The candidate set for ``setting``; ``(None,)`` means today's single documented guess."""
    check_orders_setting(setting)
    if setting == "guess":
        return (None,)
    if setting == "all":
        if problem.n_agents > MAX_ALL_AGENTS:
            raise ValidationError(
                "stage1_orders",
                f'"all" enumerates N! orders; N = {problem.n_agents} > {MAX_ALL_AGENTS}: give an integer K instead',
            )
        return nearest_orders(problem)
    return nearest_orders(problem, setting)


def induced_orders(orders: Sequence[Order | None], agent: int) -> tuple[Order | None, ...]:
    """The orders ``orders`` induce on the agents other than ``agent`` (renumbered, deduplicated)."""
    induced: list[Order | None] = []
    for order in orders:
        reduced = None if order is None else tuple(a - (a > agent) for a in order if a != agent)
        if reduced not in induced:
            induced.append(reduced)
    return tuple(induced)


def retry_orders(problem: Problem, tried: Sequence[Order | None]) -> tuple[Order, ...]:
    """The :data:`RETRY_ORDERS` nearest orders not in ``tried`` (for a failed leave-one-out)."""
    fresh = (order for order in orders_by_distance(problem) if order not in tried)
    return tuple(islice(fresh, RETRY_ORDERS))
