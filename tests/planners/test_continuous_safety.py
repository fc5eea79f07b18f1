"""Continuous-time safety: the certificate between samples and the inter-sample option,
the default (docs/design.md#safety-between-the-samples; ``inter_sample_safety=False`` is the paper's
sampled-only semantics).

Under the zero-order hold the position between two samples is a quadratic Bezier curve with
control points ``p_k, p_k + dt/2 v_k, p_{k+1}``. Pinned here:

- the control points reproduce the exact ZOH trajectory;
- ``bezier_min_norm`` is the exact minimum (closed forms, dense sampling with a Lipschitz bound)
  and ``hull_distance`` a lower bound of it;
- two agents can be far apart at every sample and still collide in between, and only the
  continuous check sees it;
- every outcome reports the continuous-time margins (``certified <= continuous <= sampled``);
  with the sampled-only semantics the compact case really cuts a wall corner between samples;
- with ``inter_sample_safety=True`` the executed trajectories are certified (the hull bound
  itself clears ``2r`` and ``r``), their control points lie in their interval rows, and the
  nominal trajectory lies in its interval rows for every bounded split;
- the default: ``MechanismOptions()`` plans and checks between the samples, the default P4 run
  of ``paper-nominal`` is ok and clears ``2r`` and ``r`` in continuous time by a check written
  here (``conftest.continuous_distance``), and the sampled-only run of the same case is ok with a
  continuous separation below ``2r`` (the paper's semantics, kept for reproduction).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import continuous_distance, independent_violations
from hypothesis import example, given, settings
from hypothesis import strategies as st

import planners
from aam_vcg_env.rendering.text import outcome_summary
from planners import scenarios
from planners.geometry.bezier import bezier_control_points, bezier_min_norm, hull_distance, separating_direction
from planners.safety import check_safety, continuous_margins

TOL = 1e-6
coordinate = st.floats(-5.0, 5.0, allow_nan=False)


def bezier(ctrl: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of the quadratic Bezier curves ``ctrl (..., 3, 2)`` at parameters ``s (M,)``: ``(M, ..., 2)``."""
    s = s.reshape((-1,) + (1,) * (ctrl.ndim - 1))
    return (1 - s) ** 2 * ctrl[..., 0, :] + 2 * s * (1 - s) * ctrl[..., 1, :] + s**2 * ctrl[..., 2, :]


# -- the geometry ---------------------------------------------------------------------------------------
def test_control_points_reproduce_the_zero_order_hold_trajectory():
    rng = np.random.default_rng(0)
    dyn = planners.Dynamics(dt=0.1)
    states = [np.array([1.0, -2.0, 3.0, 0.5])]
    controls = rng.uniform(-20, 20, (12, 2))
    for u in controls:
        states.append(dyn.A @ states[-1] + dyn.B @ u)
    states = np.array(states)
    ctrl = bezier_control_points(states, dyn.dt)
    assert ctrl.shape == (12, 3, 2)
    s = np.linspace(0, 1, 11)
    t = s[:, None, None] * dyn.dt
    exact = states[None, :-1, :2] + states[None, :-1, 2:] * t + 0.5 * controls[None] * t**2
    np.testing.assert_allclose(bezier(ctrl, s), exact, atol=1e-12)


@pytest.mark.parametrize(
    ("ctrl", "expected"),
    [
        ([[-1, 0], [0, 0], [1, 0]], 0.0),  # a segment through the origin
        ([[-1, 2], [0, 2], [1, 2]], 2.0),  # a segment at distance 2
        ([[-1, 1], [0, -1], [1, 1]], 0.0),  # the parabola (t, t^2): touches the origin at its vertex
        ([[-1, 0.5], [0, -1.5], [1, 0.5]], 0.5),  # (t, t^2 - 0.5): |q|^2 = t^4 + 1/4, min at t = 0
        ([[-1, 0], [0, -2], [1, 0]], np.sqrt(0.75)),  # (t, t^2 - 1): two minima at t^2 = 1/2
        ([[3, 4], [3, 4], [3, 4]], 5.0),  # an agent at rest
    ],
)
def test_exact_minimum_closed_forms(ctrl, expected):
    ctrl = np.array(ctrl, dtype=float)
    assert bezier_min_norm(ctrl) == pytest.approx(expected, abs=1e-12)
    assert hull_distance(ctrl) <= expected + 1e-12


@settings(max_examples=200, deadline=None)
@given(st.lists(coordinate, min_size=6, max_size=6))
def test_exact_minimum_against_dense_sampling(values):
    """``hull <= exact <= sampled``, and the exact value is no further below the sampled minimum
    than the curve can move between two samples (speed bound ``2 max ||Q_{m+1} - Q_m||``)."""
    ctrl = np.array(values).reshape(3, 2)
    samples = 20001
    dense = float(np.linalg.norm(bezier(ctrl, np.linspace(0, 1, samples)), axis=-1).min())
    exact, lower = float(bezier_min_norm(ctrl)), float(hull_distance(ctrl))
    speed = 2 * max(np.linalg.norm(ctrl[1] - ctrl[0]), np.linalg.norm(ctrl[2] - ctrl[1]))
    assert exact <= dense + 1e-12
    assert exact >= dense - speed / (2 * (samples - 1)) - 1e-12
    assert lower <= exact + 1e-12


@settings(max_examples=200, deadline=None)
@given(st.lists(coordinate, min_size=6, max_size=6))
@example([1e-8, 1.0, 0.0, 2.0, -1.0, 1.0])  # a vertex and an edge point whose norms tie in floating point
def test_separating_direction_is_the_best_single_direction(values):
    """Where the hull misses the origin, ``n = separating_direction(Q)`` attains
    ``min_m n'Q^m = hull_distance(Q)`` and no other unit direction (360 sampled) does better."""
    ctrl = np.array(values).reshape(3, 2)
    normal = separating_direction(ctrl)
    best = float((ctrl @ normal).min())
    angles = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    sampled = float((ctrl @ np.stack([np.cos(angles), np.sin(angles)])).min(axis=0).max())
    if hull_distance(ctrl) > 1e-6:  # inside (or at) the hull no direction separates: any fallback will do
        assert best >= sampled - 1e-9
        assert best == pytest.approx(float(hull_distance(ctrl)), abs=1e-9)


def test_hull_bound_is_exact_when_the_closest_point_is_a_control_point():
    ctrl = np.array([[[1.0, 1.0], [2.0, 3.0], [4.0, 1.0]]])
    assert hull_distance(ctrl)[0] == pytest.approx(np.sqrt(2.0))
    assert bezier_min_norm(ctrl)[0] == pytest.approx(np.sqrt(2.0))


def crossing_problem() -> tuple[planners.Problem, np.ndarray, np.ndarray]:
    """Two agents 1 m apart at both samples that pass *through* each other in between (10 m/s
    head-on, dt = 0.1 s): sampled separation 1 m, continuous separation 0."""
    agents = (
        planners.AgentSpec(
            x0=[-0.5, 0, 10, 0], goal=[0.5, 0, 0, 0], landing_step=1, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2)
        ),
        planners.AgentSpec(
            x0=[0.5, 0, -10, 0], goal=[-0.5, 0, 0, 0], landing_step=1, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2)
        ),
    )
    problem = planners.Problem(agents=agents)
    states = np.array([[[-0.5, 0, 10, 0], [0.5, 0, 10, 0]], [[0.5, 0, -10, 0], [-0.5, 0, -10, 0]]])
    return problem, states, np.zeros((2, 1, 2))


def test_agents_can_collide_between_samples_and_only_the_continuous_check_sees_it():
    problem, states, controls = crossing_problem()
    sampled = check_safety(problem, states, controls)
    strict = check_safety(problem, states, controls, continuous=True)
    assert sampled.min_separation == pytest.approx(1.0)
    assert sampled.min_separation_continuous == pytest.approx(0.0, abs=1e-12)
    assert sampled.min_separation_certified == pytest.approx(0.0, abs=1e-12)
    assert not any("continuous-time" in v for v in sampled.violations)
    assert any("continuous-time pairwise distance" in v for v in strict.violations)
    assert strict.continuous and not sampled.continuous and not strict.safe


def test_obstacle_corner_cut_between_samples():
    """A straight chord between two points outside a disc comes closer to it between the samples."""
    obstacle = planners.Obstacle(center=(0.0, 0.0), radius=5.0)
    agent = planners.AgentSpec(
        x0=[-0.5, 5.4, 10, 0], goal=[0.5, 5.4, 0, 0], landing_step=1, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2)
    )
    problem = planners.Problem(agents=(agent,), obstacles=(obstacle,))
    states = np.array([[[-0.5, 5.4, 10, 0], [0.5, 5.4, 10, 0]]])
    report = check_safety(problem, states, np.zeros((1, 1, 2)), continuous=True)
    at_samples = np.hypot(0.5, 5.4) - 5.0
    assert report.min_obstacle_clearance == pytest.approx(at_samples)
    assert report.min_obstacle_clearance_continuous == pytest.approx(0.4)  # at x = 0, y = 5.4
    assert report.min_obstacle_clearance_certified <= 0.4 + 1e-12
    assert continuous_margins(problem, states)[0] == np.inf  # a single agent: no pair


# -- every outcome reports it ---------------------------------------------------------------------------
def test_outcome_reports_the_continuous_margins(compact_run, tmp_path):
    outcome = compact_run("P4", n_agents=3, inter_sample_safety=False)
    assert outcome.ok and outcome.safe and not outcome.safety.continuous
    s = outcome.safety
    assert s.min_separation_certified <= outcome.min_separation_continuous <= outcome.min_separation + 1e-12
    assert s.min_obstacle_clearance_certified <= outcome.min_obstacle_clearance_continuous
    assert outcome.min_obstacle_clearance_continuous <= outcome.min_obstacle_clearance + 1e-12
    # the sampled-only plan cuts the wall's corner by ~4 mm between samples: why the option is the default
    assert outcome.min_obstacle_clearance >= outcome.problem.radius - TOL
    assert outcome.min_obstacle_clearance_continuous < outcome.problem.radius - 1e-3
    data = json.loads(outcome.save_json(tmp_path / "o.json").read_text())
    assert data["min_separation_continuous"] == outcome.min_separation_continuous
    assert data["min_obstacle_clearance_continuous"] == outcome.min_obstacle_clearance_continuous
    assert data["continuous_safety"] is False
    summary = outcome_summary(outcome)
    assert f"{outcome.min_separation_continuous:.4f} m continuous" in summary
    assert "safe                   True (checked at the samples only)" in summary
    # the default run's summary says what its verdict covers
    assert "safe                   True (checked at the samples and between them)" in outcome_summary(
        compact_run("P4", n_agents=3)
    )


def test_failed_outcome_reports_null_continuous_margins(tmp_path):
    problem = scenarios.get("compact", n_agents=3)
    outcome = planners.run(problem, [1, 1, 1], "P4", bounded_mixing=False)
    assert outcome.status is planners.Status.FINAL_INFEASIBLE
    data = json.loads(outcome.save_json(tmp_path / "o.json").read_text())
    assert data["min_separation_continuous"] is None and data["min_obstacle_clearance_continuous"] is None


# -- the inter-sample option --------------------------------------------------------------------------------
def interval_row_values(outcome: planners.Outcome, states: np.ndarray, mixing: np.ndarray) -> np.ndarray:
    """Largest value of every agent's inter-sample rows (``<= 0`` inside) for trajectories ``states``."""
    hs = outcome.allocation.halfspaces
    ctrl = bezier_control_points(states, outcome.problem.dynamics.dt)  # (N, T, 3, 2)
    worst = -np.inf
    n = outcome.n_agents
    for a in range(n):
        for b in range(n):
            if a == b:
                continue
            lhs = np.einsum("kc,kmc->km", hs.interval_normal[a, b], ctrl[a])
            rhs = hs.interval_anchor[a, b] + mixing[a, b, :-1, None] * hs.interval_gap[a, b] - hs.radius
            worst = max(worst, float((lhs - rhs).max()))
        lhs = np.einsum("okc,kmc->okm", hs.interval_obstacle_normal[a], ctrl[a])
        worst = max(worst, float((hs.interval_obstacle_offset[a] - lhs).max()))  # one offset per control point
    return worst


@pytest.mark.parametrize("variant", ["P2", "P3", "P4", "P5"])
def test_inter_sample_option_certifies_the_executed_trajectories(compact_run, variant):
    outcome = compact_run(variant, n_agents=3, inter_sample_safety=True)
    assert outcome.ok, outcome.message
    r = outcome.problem.radius
    s = outcome.safety
    assert s.continuous and outcome.safe
    # the certificate itself (no root finding) clears the radii
    assert s.min_separation_certified >= 2 * r - TOL
    assert s.min_obstacle_clearance_certified >= r - TOL
    assert outcome.min_separation_continuous >= s.min_separation_certified - 1e-12
    data = outcome.to_dict()
    assert planners.check_outcome_identities(data) == []
    if variant != "P2":  # P2 flies the Stage-1 reference: no corridors
        assert interval_row_values(outcome, outcome.states, outcome.allocation.mixing) <= TOL


def test_inter_sample_nominal_fits_its_rows_for_every_bounded_split(compact_run):
    """The feasibility-preserving bounds carry over: with mu at either end of
    ``[r_c/d_eff, 1 - r_c/d_eff]`` the nominal's control points satisfy every interval row."""
    outcome = compact_run("P4", n_agents=3, inter_sample_safety=True)
    hs = outcome.allocation.halfspaces
    low, high = hs.mixing_bounds(True)
    nominal = outcome.allocation.nominal.states
    for mixing in (low, high, 0.5 * (low + high)):
        assert interval_row_values(outcome, nominal, mixing) <= 1e-9
    assert np.all(hs.effective_gap() <= hs.gap + 1e-15)


def test_inter_sample_p5_not_above_p4(compact_run):
    p4 = compact_run("P4", n_agents=3, inter_sample_safety=True)
    p5 = compact_run("P5", n_agents=3, inter_sample_safety=True)
    assert np.sum(p5.reported_cost) <= np.sum(p4.reported_cost) * (1 + 1e-9)


def test_inter_sample_option_costs_social_valuation_on_compact(compact_run):
    """Enforcing inter-sample safety (the default) restricts every stage: it never helps here, and
    costs little against the paper's sampled-only semantics."""
    sampled, strict = compact_run("P4", n_agents=3, inter_sample_safety=False), compact_run("P4", n_agents=3)
    assert strict.social_valuation <= sampled.social_valuation
    assert (sampled.social_valuation - strict.social_valuation) / abs(sampled.social_valuation) < 1e-2


@pytest.mark.parametrize("solver", ["ipopt", "scp"])
def test_inter_sample_stage1_is_continuous_time_separated(solver):
    problem = scenarios.get("compact", n_agents=3)
    outcome = planners.run(problem, [1, 1, 100], "P2", inter_sample_safety=True, stage1_solver=solver)
    assert outcome.ok, outcome.message
    delta = problem.separation_margin
    assert outcome.safety.min_separation_certified >= 2 * problem.radius + delta - TOL
    assert outcome.safety.min_obstacle_clearance_certified >= problem.radius + delta - TOL


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"inter_sample_safety": "yes"}, "inter_sample_safety"),
        ({"continuous_safety": 1}, "continuous_safety"),
        ({"stage1_max_iter": 0}, "stage1_max_iter"),
        ({"qp_max_iter": 2.5}, "qp_max_iter"),
        ({"qp_max_iter": True}, "qp_max_iter"),
    ],
)
def test_new_options_are_validated(options, field):
    with pytest.raises(planners.ValidationError) as info:
        planners.MechanismOptions(**options)
    assert info.value.field == field


def test_continuous_safety_follows_the_option_unless_given():
    assert planners.MechanismOptions(inter_sample_safety=False).continuous_safety is False
    assert planners.MechanismOptions(inter_sample_safety=True).continuous_safety is True
    assert planners.MechanismOptions(inter_sample_safety=False, continuous_safety=True).continuous_safety is True
    assert planners.MechanismOptions(inter_sample_safety=True, continuous_safety=False).continuous_safety is False


# -- the default: safety between the samples too ---------------------------------------------------
def test_the_default_options_plan_and_check_between_the_samples():
    options = planners.MechanismOptions()
    assert options.inter_sample_safety is True and options.continuous_safety is True
    assert planners.MechanismOptions.from_mapping({}).continuous_safety is True


def independent_continuous_margins(problem: planners.Problem, outcome: planners.Outcome) -> tuple[float, float]:
    """The least pairwise distance and obstacle clearance over continuous time of the executed
    trajectories, from the exact zero-order-hold curves (``conftest.continuous_distance``: roots of
    the quartic, no code of :mod:`planners.safety`)."""
    pos, vel, u, dt = outcome.states[:, :, :2], outcome.states[:, :, 2:], outcome.controls, problem.dynamics.dt
    n = problem.n_agents
    separation = min(
        continuous_distance(pos[i] - pos[j], vel[i] - vel[j], u[i] - u[j], dt)
        for i in range(n)
        for j in range(i + 1, n)
    )
    clearance = min(
        continuous_distance(pos[i] - np.asarray(o.center, dtype=float), vel[i], u[i], dt) - o.radius
        for i in range(n)
        for o in problem.obstacles
    )
    return separation, clearance


def test_the_default_nominal_run_is_safe_between_the_samples(nominal_problem, nominal_run):
    outcome = nominal_run("P4")
    assert outcome.status is planners.Status.OK, outcome.message
    assert outcome.safe and outcome.safety.continuous
    r = nominal_problem.radius
    separation, clearance = independent_continuous_margins(nominal_problem, outcome)
    assert separation >= 2 * r - 1e-6, separation
    assert clearance >= r - 1e-6, clearance
    assert independent_violations(nominal_problem, outcome.states, outcome.controls, continuous=True) == []
    # the outcome reports the same margins
    assert outcome.min_separation_continuous == pytest.approx(separation, abs=1e-9)
    assert outcome.min_obstacle_clearance_continuous == pytest.approx(clearance, abs=1e-9)


def test_the_sampled_only_nominal_run_dips_below_2r_between_the_samples(nominal_problem, nominal_run):
    """The paper's semantics (``inter_sample_safety=False``): safe at every sample, so ``ok``, while
    two aircraft come closer than ``2r`` between samples (0.594 m) and one cuts a wall (0.279 m)."""
    outcome = nominal_run("P4", inter_sample_safety=False)
    assert outcome.status is planners.Status.OK, outcome.message
    assert outcome.safe and not outcome.safety.continuous
    r = nominal_problem.radius
    assert independent_violations(nominal_problem, outcome.states, outcome.controls) == []  # at the samples
    separation, clearance = independent_continuous_margins(nominal_problem, outcome)
    assert separation < 2 * r - 1e-3, separation
    assert clearance < r - 1e-3, clearance
    assert outcome.min_separation_continuous == pytest.approx(separation, abs=1e-9)
    assert outcome.min_separation_continuous < 0.6
