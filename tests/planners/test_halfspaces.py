"""Corridor geometry of ``planners.geometry.halfspaces`` (docs/design.md#corridors-and-mixing-variables).

Pure numpy: no solver runs except in the last test, which checks a real (compact) allocation.
The geometric facts pinned here:

- with a reconciled split, agent ``a``'s row against ``b`` and ``b``'s row against ``a`` are two
  parallel halfplanes ``2 r_c >= 2r`` apart, so any two points of the two corridors are ``>= 2r`` apart;
- for every split inside ``mixing_bounds(True)`` the nominal positions lie inside their own rows,
  and the bounds are tight (just outside them a nominal position leaves its corridor);
- ``reconcile_mixing`` gives ``mu*_ab = (mu_ab + 1 - mu_ba) / 2`` and ``mu*_ba = 1 - mu*_ab``;
- obstacle rows keep every point of the corridor ``>= rho + r_c`` from the obstacle centre.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_agent
from hypothesis import given, settings
from hypothesis import strategies as st

import planners
from planners.geometry.halfspaces import build_halfspaces, corridor_rows, reconcile_mixing
from planners.geometry.margins import corridor_radius
from planners.safety import pairwise_min_distance

SETTINGS = settings(max_examples=60, deadline=None)
RADIUS = 0.3
MARGIN = 1e-3
R_C = RADIUS + MARGIN / 4


def host_problem(n_agents: int, obstacles=()) -> planners.Problem:
    """A valid problem with ``n_agents`` agents parked far away from the test geometry.

    ``build_halfspaces`` only reads the radius, the margin and the obstacles of the problem; the
    nominal positions are passed separately, so the agents themselves just need to validate.
    """
    agents = tuple(make_agent([1000.0, 10.0 * i], [1000.0, 10.0 * i], 5) for i in range(n_agents))
    return planners.Problem(agents=agents, radius=RADIUS, separation_margin=MARGIN, obstacles=tuple(obstacles))


def pair_positions(p_a, angle: float, gap: float) -> np.ndarray:
    """Nominal positions ``(2, 1, 2)`` of two agents ``gap`` apart in direction ``angle``."""
    p_a = np.asarray(p_a, dtype=float)
    p_b = p_a + gap * np.array([np.cos(angle), np.sin(angle)])
    return np.stack([p_a, p_b])[:, None, :]


def project_into(points: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Move each point of ``points (M, 2)`` violating ``normal' p <= offset`` onto its boundary."""
    excess = np.maximum(points @ normal - offset, 0.0)
    return points - excess[:, None] * normal[None, :]


def row_values(A: np.ndarray, b: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """``A_k p_k - b_k`` for every step and row (``<= 0`` means inside)."""
    return np.einsum("krc,kc->kr", A, positions) - b


def random_positions(rng: np.random.Generator, n_agents: int, steps: int, min_gap: float) -> np.ndarray:
    """``(N, steps, 2)`` random nominal positions with every pairwise distance ``>= min_gap``."""
    for _ in range(1000):
        pos = rng.uniform(-6.0, 6.0, (n_agents, steps, 2))
        if pairwise_min_distance(pos) >= min_gap:
            return pos
    raise AssertionError("could not draw separated positions")


def random_bounded_claims(rng: np.random.Generator, halfspaces) -> np.ndarray:
    """Claims ``mu_ab`` drawn uniformly inside ``mixing_bounds(True)``, independently per ordered pair."""
    low, high = halfspaces.mixing_bounds(True)
    return low + rng.uniform(0.0, 1.0, low.shape) * (high - low)


# -- bounds and radius -----------------------------------------------------------------------------------
def test_corridor_radius_is_r_plus_quarter_margin():
    assert corridor_radius(host_problem(2)) == pytest.approx(R_C, abs=1e-15)


def test_mixing_bounds_values():
    """Bounded: ``[r_c/d, 1 - r_c/d]`` per pair and step; unbounded (the paper's): ``[0, 1]``."""
    positions = np.stack([pair_positions([0.0, 0.0], 0.3, gap)[:, 0] for gap in (0.61, 1.0, 4.0)], axis=1)
    hs = build_halfspaces(host_problem(2), positions)
    low, high = hs.mixing_bounds(True)
    expected = R_C / np.array([0.61, 1.0, 4.0])
    np.testing.assert_allclose(low[0, 1], expected, rtol=1e-12)
    np.testing.assert_allclose(low[1, 0], expected, rtol=1e-12)
    np.testing.assert_allclose(high[0, 1], 1.0 - expected, rtol=1e-12)
    low_u, high_u = hs.mixing_bounds(False)
    assert np.all(low_u == 0.0) and np.all(high_u == 1.0)


def test_halfspace_library_fields_for_one_pair():
    """``n_ab`` points from a to b, ``n_ba = -n_ab``, ``d_ab = ||p_b - p_a||``, ``s_ab = n_ab' p_a``."""
    positions = pair_positions([1.0, -2.0], 0.7, 2.5)
    hs = build_halfspaces(host_problem(2), positions)
    n = np.array([np.cos(0.7), np.sin(0.7)])
    np.testing.assert_allclose(hs.normal[0, 1, 0], n, atol=1e-14)
    np.testing.assert_allclose(hs.normal[1, 0, 0], -n, atol=1e-14)
    np.testing.assert_allclose(hs.gap[0, 1, 0], 2.5, rtol=1e-13)
    np.testing.assert_allclose(hs.gap[1, 0, 0], 2.5, rtol=1e-13)
    np.testing.assert_allclose(hs.anchor[0, 1, 0], n @ positions[0, 0], rtol=1e-13)
    np.testing.assert_allclose(hs.anchor[1, 0, 0], -n @ positions[1, 0], rtol=1e-13)
    assert np.all(hs.normal[0, 0] == 0.0) and np.all(hs.normal[1, 1] == 0.0)


# -- pairwise separation ---------------------------------------------------------------------------------
@SETTINGS
@given(
    x=st.floats(-50, 50),
    y=st.floats(-50, 50),
    angle=st.floats(0.0, 2 * np.pi),
    gap=st.floats(2 * R_C + 1e-6, 20.0),
    claim_a=st.floats(0.0, 1.0),
    claim_b=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_reconciled_pair_corridors_are_2r_apart(x, y, angle, gap, claim_a, claim_b, seed):
    """Any point of i's row and any point of j's row (reconciled split) are >= 2r apart."""
    hs = build_halfspaces(host_problem(2), pair_positions([x, y], angle, gap))
    low, high = hs.mixing_bounds(True)
    claimed = np.zeros((2, 2, 1))
    claimed[0, 1] = low[0, 1] + claim_a * (high[0, 1] - low[0, 1])
    claimed[1, 0] = low[1, 0] + claim_b * (high[1, 0] - low[1, 0])
    mixing = reconcile_mixing(claimed)
    A0, b0 = corridor_rows(hs, mixing, 0)
    A1, b1 = corridor_rows(hs, mixing, 1)
    n0, n1 = A0[0, 0], A1[0, 0]
    # the two rows are parallel halfplanes facing each other
    np.testing.assert_allclose(n1, -n0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(n0), 1.0, rtol=1e-12)
    # {n0'p <= b0} and {n0'p >= -b1}: their distance is -b1 - b0, exactly 2 r_c
    distance = -b1[0, 0] - b0[0, 0]
    assert distance >= 2 * RADIUS
    assert distance == pytest.approx(2 * R_C, abs=1e-9)
    # sampled points of both corridors
    rng = np.random.default_rng(seed)
    centre = np.array([x, y])
    pts0 = project_into(centre + rng.uniform(-30, 30, (60, 2)), n0, b0[0, 0])
    pts1 = project_into(centre + rng.uniform(-30, 30, (60, 2)), n1, b1[0, 0])
    assert np.all(pts0 @ n0 <= b0[0, 0] + 1e-9) and np.all(pts1 @ n1 <= b1[0, 0] + 1e-9)
    dists = np.linalg.norm(pts0[:, None, :] - pts1[None, :, :], axis=-1)
    assert dists.min() >= 2 * RADIUS - 1e-9


@SETTINGS
@given(
    seed=st.integers(0, 2**32 - 1),
    n_agents=st.integers(2, 5),
    steps=st.integers(1, 4),
)
def test_every_pair_and_step_separated_in_multi_agent_library(seed, n_agents, steps):
    """For N agents over several steps: every pair of reconciled rows is 2 r_c apart along n_ab."""
    rng = np.random.default_rng(seed)
    positions = random_positions(rng, n_agents, steps, 2 * R_C + 1e-6)
    hs = build_halfspaces(host_problem(n_agents), positions)
    mixing = reconcile_mixing(random_bounded_claims(rng, hs))
    rows = [corridor_rows(hs, mixing, a) for a in range(n_agents)]
    for a in range(n_agents):
        A, b = rows[a]
        assert A.shape == (steps, n_agents - 1, 2) and b.shape == (steps, n_agents - 1)
        for b_idx in range(a + 1, n_agents):
            row_ab = b_idx - 1  # others of a are range(N) without a, in order
            row_ba = a  # a < b_idx, so a keeps its index among b's others
            A_b, b_b = rows[b_idx]
            np.testing.assert_allclose(A_b[:, row_ba], -A[:, row_ab], atol=1e-12)
            gap = -b_b[:, row_ba] - b[:, row_ab]
            np.testing.assert_allclose(gap, 2 * R_C, atol=1e-9)


# -- the nominal positions inside their own corridors ----------------------------------------------------
@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n_agents=st.integers(2, 5), steps=st.integers(1, 4))
def test_nominal_positions_inside_own_rows_for_bounded_splits(seed, n_agents, steps):
    """For every reconciled split inside ``mixing_bounds(True)``, each nominal position is in its corridor."""
    rng = np.random.default_rng(seed)
    positions = random_positions(rng, n_agents, steps, 2 * R_C + 1e-6)
    hs = build_halfspaces(host_problem(n_agents), positions)
    low, high = hs.mixing_bounds(True)
    claimed = random_bounded_claims(rng, hs)
    # the extremes of the bounds are splits too
    claimed[0, 1] = low[0, 1]
    claimed[1, 0] = high[1, 0]
    mixing = reconcile_mixing(claimed)
    off = ~np.eye(n_agents, dtype=bool)
    assert np.all(mixing[off] >= low[off] - 1e-12) and np.all(mixing[off] <= high[off] + 1e-12)
    for a in range(n_agents):
        A, b = corridor_rows(hs, mixing, a)
        assert row_values(A, b, positions[a]).max() <= 1e-9


@SETTINGS
@given(
    angle=st.floats(0.0, 2 * np.pi),
    gap=st.floats(2 * R_C + 1e-3, 10.0),
    eps=st.floats(1e-4, 0.05),
)
def test_mixing_bounds_are_tight(angle, gap, eps):
    """At ``mu_ab = r_c/d`` agent a's nominal position is on its row; just below it is outside.

    This is why the paper's unbounded ``mu in [0, 1]`` can make a final re-solve infeasible.
    """
    positions = pair_positions([0.0, 0.0], angle, gap)
    hs = build_halfspaces(host_problem(2), positions)
    low, _ = hs.mixing_bounds(True)
    mixing = np.zeros((2, 2, 1))
    mixing[0, 1] = low[0, 1]
    mixing[1, 0] = 1.0 - low[0, 1]
    A, b = corridor_rows(hs, mixing, 0)
    assert row_values(A, b, positions[0])[0, 0] == pytest.approx(0.0, abs=1e-9)
    # b's nominal position is then deep inside its own row (mu_ba = 1 - r_c/d)
    A1, b1 = corridor_rows(hs, mixing, 1)
    assert row_values(A1, b1, positions[1])[0, 0] == pytest.approx(-(gap - 2 * R_C), abs=1e-9)
    mu = max(low[0, 1, 0] - eps, 0.0)
    mixing[0, 1], mixing[1, 0] = mu, 1.0 - mu
    A, b = corridor_rows(hs, mixing, 0)
    assert row_values(A, b, positions[0])[0, 0] > 0.0


# -- reconciliation --------------------------------------------------------------------------------------
@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n_agents=st.integers(1, 6), steps=st.integers(1, 5))
def test_reconcile_mixing_algebra(seed, n_agents, steps):
    """``mu*_ab = (mu_ab + 1 - mu_ba)/2``, ``mu*_ab + mu*_ba = 1``, zero diagonal, input untouched."""
    rng = np.random.default_rng(seed)
    claimed = rng.uniform(0.0, 1.0, (n_agents, n_agents, steps))
    before = claimed.copy()
    mixing = reconcile_mixing(claimed)
    np.testing.assert_array_equal(claimed, before)
    assert mixing.shape == claimed.shape
    off = ~np.eye(n_agents, dtype=bool)
    np.testing.assert_allclose((mixing + np.swapaxes(mixing, 0, 1))[off], 1.0, atol=1e-15)
    np.testing.assert_array_equal(mixing[~off], 0.0)
    for a in range(n_agents):
        for b in range(n_agents):
            if a != b:
                np.testing.assert_allclose(mixing[a, b], 0.5 * (claimed[a, b] + 1.0 - claimed[b, a]), atol=1e-15)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n_agents=st.integers(2, 5))
def test_reconcile_consistent_claims_is_fixed_point(seed, n_agents):
    """Claims that already satisfy ``mu_ba = 1 - mu_ab`` are kept; reconciling twice changes nothing."""
    rng = np.random.default_rng(seed)
    claimed = rng.uniform(0.0, 1.0, (n_agents, n_agents, 3))
    upper = np.triu(np.ones((n_agents, n_agents), dtype=bool), k=1)
    claimed = np.where(upper[..., None], claimed, 1.0 - np.swapaxes(claimed, 0, 1))
    off = ~np.eye(n_agents, dtype=bool)
    once = reconcile_mixing(claimed)
    np.testing.assert_allclose(once[off], claimed[off], atol=1e-15)
    np.testing.assert_allclose(reconcile_mixing(once), once, atol=1e-15)


def test_reconcile_over_claims_split_the_excess():
    """Both agents claim 0.8 of the gap: each gets half, the excess 0.6 is shared equally."""
    claimed = np.zeros((2, 2, 1))
    claimed[0, 1], claimed[1, 0] = 0.8, 0.8
    mixing = reconcile_mixing(claimed)
    assert mixing[0, 1, 0] == pytest.approx(0.5, abs=1e-15)
    assert mixing[1, 0, 0] == pytest.approx(0.5, abs=1e-15)
    claimed[0, 1], claimed[1, 0] = 0.9, 0.3  # 0.2 of the gap is unclaimed: a gets 0.1 more
    mixing = reconcile_mixing(claimed)
    assert mixing[0, 1, 0] == pytest.approx(0.8, abs=1e-15)
    assert mixing[1, 0, 0] == pytest.approx(0.2, abs=1e-15)


# -- obstacle rows ---------------------------------------------------------------------------------------
@SETTINGS
@given(
    cx=st.floats(-20, 20),
    cy=st.floats(-20, 20),
    rho=st.floats(0.1, 6.0),
    angle=st.floats(0.0, 2 * np.pi),
    clearance=st.floats(R_C, 10.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_obstacle_rows_keep_centre_clear(cx, cy, rho, angle, clearance, seed):
    """Every point satisfying the obstacle row is ``>= rho + r_c >= rho + r`` from the centre;
    the row is the tangent plane of the inflated disc and contains the nominal position."""
    centre = np.array([cx, cy])
    direction = np.array([np.cos(angle), np.sin(angle)])
    nominal = centre + (rho + clearance) * direction
    obstacle = planners.Obstacle(center=centre, radius=rho)
    positions = np.stack([nominal, nominal + 50.0 * direction])[:, None, :]  # agent 1 far out
    hs = build_halfspaces(host_problem(2, obstacles=(obstacle,)), positions)
    mixing = reconcile_mixing(random_bounded_claims(np.random.default_rng(seed), hs))
    A, b = corridor_rows(hs, mixing, 0)
    assert A.shape == (1, 2, 2)  # one pairwise row, then one obstacle row
    obs_a, obs_b = A[0, 1], b[0, 1]
    np.testing.assert_allclose(-obs_a, direction, atol=1e-9)  # the outward normal at the nominal point
    assert nominal @ obs_a <= obs_b + 1e-9  # nominal inside (clearance >= r_c)
    tangent_point = centre + (rho + R_C) * direction
    assert tangent_point @ obs_a == pytest.approx(obs_b, abs=1e-9)
    rng = np.random.default_rng(seed)
    points = project_into(centre + rng.uniform(-40, 40, (200, 2)), obs_a, obs_b)
    dist = np.linalg.norm(points - centre, axis=-1)
    assert dist.min() >= rho + R_C - 1e-9
    assert dist.min() >= rho + RADIUS


# -- a real allocation -----------------------------------------------------------------------------------
@pytest.mark.parametrize("variant", ["P3", "P4", "P5"])
def test_compact_allocation_lies_in_its_corridors(compact_run, variant):
    """On a solved compact case: mu* is consistent and within bounds, and the nominal, the final
    and the executed positions of every agent satisfy its corridor rows at every step."""
    outcome = compact_run(variant)
    assert outcome.ok, outcome.message
    alloc = outcome.allocation
    hs, mixing = alloc.halfspaces, alloc.mixing
    n = outcome.n_agents
    off = ~np.eye(n, dtype=bool)
    np.testing.assert_allclose((mixing + np.swapaxes(mixing, 0, 1))[off], 1.0, atol=1e-9)
    low, high = hs.mixing_bounds(True)
    assert np.all(mixing[off] >= low[off] - 1e-9) and np.all(mixing[off] <= high[off] + 1e-9)
    for a in range(n):
        A, b = corridor_rows(hs, mixing, a)
        assert row_values(A, b, alloc.nominal.positions[a]).max() <= 1e-9
        assert row_values(A, b, alloc.trajectories.positions[a]).max() <= 1e-6
        assert row_values(A, b, outcome.states[a, :, :2]).max() <= 1e-6
