"""planners.corridors.screening: the check-and-add loop both screened QPs share, on stand-in solves.

The real QPs are checked against their full versions in test_screened_qp.py and
test_screened_joint_qp.py; this pins the loop itself: which items it adds, when it stops, what it
counts."""

from __future__ import annotations

import numpy as np
import pytest

from planners.corridors.screening import (
    check_and_add,
    mixing_columns,
    row_bounds,
    screened_items,
    screened_profile,
    screens,
)
from planners.solvers.piqp_sparse import QPSolution
from planners.solvers.settings import CORRIDOR_ADD_TOL

#: six rows in three items; the stand-in "solution" z is the set of active items after the solve
ITEM = np.array([0, 0, 1, 1, 2, 2])


def stand_in(results: list[str], iterations: int = 7):
    """A ``solve_active`` whose i-th call returns status ``results[i]`` and ``z`` = the active mask."""
    calls = []

    def solve_active(active):
        calls.append(active.copy())
        status = results[len(calls) - 1]
        return active.astype(float), "mu", QPSolution(np.zeros(1), status, iterations, np.zeros(0))

    return solve_active, calls


def test_violated_rows_left_out_add_their_items_until_none_is():
    """Item 2 is left out and violated while item 1 is active, then every row holds: two solves, and
    only the violated item was added (item 1's rows, though active, never count)."""

    def slack(z):  # the rows of item 2 are violated by more than the tolerance until it is active
        rows = np.zeros(len(ITEM))
        rows[ITEM == 2] = 0.0 if z[2] else -10 * CORRIDOR_ADD_TOL
        rows[ITEM == 1] = -1.0  # active rows: never a reason to add
        return rows

    solve_active, calls = stand_in(["solved", "solved"])
    active = np.array([False, True, False])
    end = check_and_add(solve_active, slack, ITEM, active)
    assert end.solves == 2 and end.iterations == 14 and end.extra == "mu"
    np.testing.assert_array_equal(calls[0], [False, True, False])
    np.testing.assert_array_equal(active, [False, True, True])
    assert end.solution.solved


def test_a_violation_within_the_tolerance_adds_nothing():
    solve_active, calls = stand_in(["solved"])
    active = np.array([True, False, False])
    end = check_and_add(solve_active, lambda z: np.full(len(ITEM), -0.5 * CORRIDOR_ADD_TOL), ITEM, active)
    assert end.solves == 1 and len(calls) == 1
    np.testing.assert_array_equal(active, [True, False, False])


def test_a_failed_solve_ends_the_loop_with_its_status():
    solve_active, _ = stand_in(["max_iter_reached", "solved"])
    end = check_and_add(solve_active, lambda z: np.full(len(ITEM), -1.0), ITEM, np.zeros(3, dtype=bool))
    assert end.solves == 1 and not end.solution.solved and end.solution.status == "max_iter_reached"


def test_the_screen_takes_every_item_with_a_row_near_the_start():
    slack = np.array([3.0, 0.5, 7.0, 9.0, 1.0, 1.2])
    np.testing.assert_array_equal(screened_items(ITEM, slack, 3, 1.0), [True, False, True])
    np.testing.assert_array_equal(screened_items(ITEM, slack, 3, 0.0), [False, False, False])


def test_a_screened_qp_needs_a_piqp_profile_and_a_margin():
    assert screened_profile("piqp_tight", 1.0, "joint").backend == "piqp"
    with pytest.raises(ValueError, match="profile: a screened joint QP is solved by PIQP"):
        screened_profile("ipopt", 1.0, "joint")
    with pytest.raises(ValueError, match="screen_margin"):
        screened_profile("piqp", float("nan"), "corridor")


def test_only_a_piqp_profile_with_a_finite_margin_is_screened():
    assert screens("piqp_tight", 1.0) and screens("piqp", 0.0)
    assert not screens("piqp", float("inf")) and not screens("ipopt", 1.0)


def test_mixing_columns_and_row_bounds():
    """Rows 0 and 2 use mu 5, row 1 none, row 3 mu 2: two columns in index order, -gap in them."""
    G = np.eye(4)
    full, mu_items = mixing_columns(G, np.array([1.0, 9.0, 3.0, 4.0]), np.array([5, -1, 5, 2]))
    np.testing.assert_array_equal(mu_items, [2, 5])
    np.testing.assert_array_equal(full.toarray()[:, 4:], [[0, -1], [0, 0], [0, -3], [-4, 0]])
    h_l, h_u = row_bounds(np.array([1.0, 2.0]), np.array([True, False]))
    np.testing.assert_array_equal(h_l, [-np.inf, 2.0])
    np.testing.assert_array_equal(h_u, [1.0, np.inf])
