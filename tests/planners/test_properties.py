"""Property-based tests over the scenario space.

Random agent counts (2-5), starts, goals, landing steps, cost scales, obstacles (none, a random
disc, or a tunnel of two walls with a random opening) and multipliers in the allowed range.
For every draw the input is either refused with a :class:`planners.ValidationError` naming a
field, or both P4 and P5 return an outcome with a status, and

- an ``ok`` (or ``pivot_failed``) outcome passes an *independent* check written in the tests
  (``conftest.independent_violations``, explicit numpy, not :mod:`planners.safety`): pairwise
  distance ``>= 2r``, obstacle clearance ``>= r``, speed and control bounds, dynamics residual,
  start and landing, and the continuous-time distances when the outcome's verdict includes them
  (it does by default: P4 and P5 run with the default inter-sample safety, and their verdict must
  cover the whole path);
  its numbers are finite, its costs recompute, the transfer identities hold (here and from its
  JSON), and the continuous-time margins are ordered ``certified <= continuous <= sampled``;
- a failed outcome has no numbers (NaN) and is never called safe;
- where both are ok, P5's reported social cost is not above P4's;
- none of this can hold vacuously: the hand-made valid draw must solve (P4 and P5 ``ok``), and of
  the draws validation accepts at least :data:`MIN_OK_SHARE` (60 %) must solve under both
  variants (``unsafe`` and ``pivot_failed`` do not count as solved). The ci draws solve 6 of 6
  accepted per band (one refused each) and 5 of 5 with the inter-sample option.

A second property runs the inter-sample option (the default, passed explicitly) on P3-P5 and
falsifies its certificate by dense sampling.

**Profiles.** ``HYPOTHESIS_PROFILE=ci`` (the default: few, derandomized examples, so CI is
reproducible and a couple of minutes long) or ``HYPOTHESIS_PROFILE=nightly`` (many more, random,
failures kept in the example database):

    HYPOTHESIS_PROFILE=nightly python -m pytest tests/planners/test_properties.py -n 2 --hypothesis-show-statistics
"""

from __future__ import annotations

import os
from collections import Counter

import numpy as np
import pytest
from conftest import SAFETY_TOL as TOL
from conftest import independent_violations, quadratic_cost
from hypothesis import HealthCheck, example, given, settings
from hypothesis import event as hypothesis_event
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

import planners
from planners.scenarios import NOMINAL_Q, NOMINAL_R

_COMMON = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large]}
# per agent-count band (the main property runs once for 2-3 and once for 4-5 agents, so the two
# bands run in parallel under xdist)
settings.register_profile("ci", max_examples=7, derandomize=True, **_COMMON)
settings.register_profile("nightly", max_examples=150, **_COMMON)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
if PROFILE not in ("ci", "nightly"):
    raise ValueError(f"HYPOTHESIS_PROFILE: expected 'ci' or 'nightly', got {PROFILE!r}")
#: the inter-sample property solves bigger NLPs: a third as many examples
SETTINGS = settings(settings.get_profile(PROFILE))
INTER_SAMPLE_SETTINGS = settings(SETTINGS, max_examples=max(5, (2 * SETTINGS.max_examples) // 3))

DT, V_MAX, U_MAX, RADIUS = 0.1, 10.5, 22.5, 0.3
HORIZONS = (40, 60)  # few distinct horizons: built solvers (one per shape) are reused across draws


def event(label: str) -> None:
    """``hypothesis.event`` (the statistics of ``--hypothesis-show-statistics``), a no-op outside @given."""
    try:
        hypothesis_event(label)
    except InvalidArgument:
        pass


# -- the scenario space ------------------------------------------------------------------------------------
@st.composite
def obstacles(draw) -> tuple[planners.Obstacle, ...]:
    kind = draw(st.sampled_from(["none", "disc", "tunnel"]))
    if kind == "none":
        return ()
    if kind == "disc":
        center = (draw(st.floats(-1.0, 1.0)), draw(st.floats(-3.0, 3.0)))
        return (planners.Obstacle(center=center, radius=draw(st.floats(0.3, 1.5))),)
    half_opening, wall = draw(st.floats(0.45, 1.2)), draw(st.floats(1.0, 3.0))
    return tuple(planners.Obstacle(center=(0.0, s * (half_opening + wall)), radius=wall) for s in (1, -1))


@st.composite
def scenario_draws(draw, min_agents: int = 2, max_agents: int = 5) -> dict:
    """Plain data of one draw (building the Problem is part of the property: it may be refused)."""
    n = draw(st.integers(min_agents, max_agents))
    horizon = draw(st.sampled_from(HORIZONS))
    spacing = draw(st.floats(0.5, 1.6))  # below 2r + delta = 0.601 m the starts overlap: refused
    start_y = spacing * (np.arange(n) - (n - 1) / 2)
    goal_y = spacing * (np.array(draw(st.permutations(range(n)))) - (n - 1) / 2)
    agents = []
    for i in range(n):
        agents.append(
            {
                "x0": [draw(st.floats(4.0, 7.0)), start_y[i], draw(st.floats(-0.5, 0.5)), draw(st.floats(-0.5, 0.5))],
                "goal": [draw(st.floats(-7.0, -4.0)), goal_y[i], 0.0, 0.0],
                "landing_step": draw(st.integers(20, horizon)),  # below ~18 steps no agent lands in time
                "scale": 10 ** draw(st.floats(0.0, np.log10(50.0))),
            }
        )
    multipliers = [10 ** draw(st.floats(-2.0, 2.0)) for _ in range(n)]
    return {"agents": agents, "obstacles": draw(obstacles()), "horizon": horizon, "multipliers": multipliers}


def build(data: dict) -> planners.Problem:
    agents = tuple(
        planners.AgentSpec(
            x0=a["x0"],
            goal=a["goal"],
            landing_step=a["landing_step"],
            Q=a["scale"] * NOMINAL_Q,
            Qf=a["scale"] * NOMINAL_Q,
            R=a["scale"] * NOMINAL_R,
        )
        for a in data["agents"]
    )
    return planners.Problem(
        agents=agents,
        dynamics=planners.Dynamics(dt=DT, v_max=V_MAX, u_max=U_MAX),
        radius=RADIUS,
        obstacles=data["obstacles"],
        horizon_steps=data["horizon"],
        name="property",
    )


#: a draw that is valid and solves (compact-like, one tunnel), and one the validation refuses
VALID = {
    "agents": [
        {"x0": [6.0, 0.6, 0.0, 0.0], "goal": [-6.0, -0.6, 0.0, 0.0], "landing_step": 35, "scale": 1.0},
        {"x0": [6.0, -0.6, 0.0, 0.0], "goal": [-6.0, 0.6, 0.0, 0.0], "landing_step": 30, "scale": 5.0},
    ],
    "obstacles": (planners.Obstacle(center=(0.0, 2.5), radius=2.0), planners.Obstacle(center=(0.0, -2.5), radius=2.0)),
    "horizon": 40,
    "multipliers": [1.0, 100.0],
}
OVERLAPPING = {**VALID, "agents": [{**a, "x0": [6.0, 0.1 * i, 0.0, 0.0]} for i, a in enumerate(VALID["agents"])]}


# -- the independent checks --------------------------------------------------------------------------------
def check_outcome(problem: planners.Problem, outcome: planners.Outcome) -> None:
    status = outcome.status
    event(f"{outcome.variant} {status.value}")
    assert isinstance(status, planners.Status)
    if status in (planners.Status.OK, planners.Status.PIVOT_FAILED):
        assert outcome.safe
        continuous = outcome.safety.continuous
        assert independent_violations(problem, outcome.states, outcome.controls, continuous) == []
        numbers = [outcome.true_cost, outcome.reported_cost, outcome.transfer, outcome.utility]
        assert all(np.all(np.isfinite(v)) for v in numbers) and np.isfinite(outcome.social_valuation)
        for i, agent in enumerate(problem.agents):
            cost = quadratic_cost(outcome.states[i], outcome.controls[i], agent.goal, agent.Q, agent.Qf, agent.R)
            assert outcome.true_cost[i] == pytest.approx(cost, rel=1e-9)
        reported = outcome.reported_cost
        scale = max(1.0, float(np.abs(reported).max()))
        pivot = outcome.pivot_cost.copy()
        for i in outcome.failed_pivots:  # a failed leave-one-out run: the fallback pivot, a zero transfer
            assert pivot[i] == pytest.approx(reported.sum() - reported[i], rel=1e-12)
        assert (status is planners.Status.PIVOT_FAILED) == bool(outcome.failed_pivots)
        expected_t = np.where(np.isnan(pivot), 0.0, reported.sum() - reported - pivot)
        np.testing.assert_allclose(outcome.transfer, expected_t, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(outcome.utility, -outcome.true_cost - outcome.transfer, rtol=0, atol=1e-9 * scale)
        assert outcome.social_valuation == pytest.approx(-outcome.true_cost.sum(), rel=1e-12)
        assert planners.check_outcome_identities(outcome.to_dict(include_timings=False)) == []
        s = outcome.safety
        assert s.min_separation_certified <= outcome.min_separation_continuous + 1e-12
        assert outcome.min_separation_continuous <= outcome.min_separation + 1e-12
        assert s.min_obstacle_clearance_certified <= outcome.min_obstacle_clearance_continuous + 1e-12
        assert outcome.min_obstacle_clearance_continuous <= outcome.min_obstacle_clearance + 1e-12
    elif status is planners.Status.UNSAFE:  # allowed, but then the independent check must agree
        assert not outcome.safe
        assert independent_violations(problem, outcome.states, outcome.controls, outcome.safety.continuous)
    else:
        assert not outcome.safe and outcome.message
        assert np.all(np.isnan(outcome.utility)) and np.isnan(outcome.social_valuation)
        assert np.all(np.isnan(outcome.states))


# -- the properties -------------------------------------------------------------------------------------------
#: the least share of the drawn problems (those validation accepts) whose P4 and P5 runs must both be
#: ``ok``: with no floor, a planner that failed every run would pass (the ci draws: see the tests)
MIN_OK_SHARE = 0.6


def assert_enough_solved(tally: Counter) -> None:
    """At least one accepted draw, and :data:`MIN_OK_SHARE` of the accepted ones solved."""
    accepted = sum(n for label, n in tally.items() if label != "refused")
    assert accepted >= 1, tally
    assert tally["ok"] >= MIN_OK_SHARE * accepted, tally


@pytest.mark.parametrize("agents", [(2, 3), (4, 5)], ids=["2-3 agents", "4-5 agents"])
def test_every_draw_is_refused_or_has_a_checked_status(agents):
    tally: Counter = Counter()

    @SETTINGS
    @given(data=st.data())
    def every_draw(data):
        tally[check_draw(data.draw(scenario_draws(*agents), label="scenario"))] += 1

    every_draw()
    assert_enough_solved(tally)


def test_the_valid_draw_solves():
    """The hand-made valid draw is accepted and both P4 and P5 solve it (``ok``, every check passed)."""
    assert check_draw(VALID) == "ok"


def test_the_overlapping_draw_is_refused():
    assert check_draw(OVERLAPPING) == "refused"


def check_draw(data: dict) -> str:
    """Check one draw; returns ``"refused"``, ``"ok"`` (P4 and P5 both ok) or ``"not solved"``."""
    try:
        problem = build(data)
    except planners.ValidationError as exc:
        event(f"refused: {exc.field.split('.')[-1]}")
        assert exc.field and exc.reason
        assert str(exc).startswith(exc.field)
        return "refused"
    p4 = planners.run(problem, data["multipliers"], "P4")
    p5 = planners.run(problem, data["multipliers"], "P5")
    assert p4.safety.continuous and p5.safety.continuous  # the default verdict covers the whole path
    check_outcome(problem, p4)
    check_outcome(problem, p5)
    usable = (planners.Status.OK, planners.Status.PIVOT_FAILED)
    if p4.status in usable and p5.status in usable:
        p4_social, p5_social = p4.reported_cost.sum(), p5.reported_cost.sum()
        assert p5_social <= p4_social * (1 + 1e-6) + 1e-6, (p5_social, p4_social)
    return "ok" if p4.ok and p5.ok else "not solved"


def dense_min_distance(problem: planners.Problem, states: np.ndarray, samples: int = 16) -> tuple[float, float]:
    """Pairwise and obstacle margins at ``samples`` points per interval of the exact ZOH trajectory
    (a falsifier of the certificate, independent of :mod:`planners.safety`)."""
    dt = problem.dynamics.dt
    t = np.linspace(0.0, dt, samples)[:, None, None, None]
    p, v = states[None, :, :-1, :2], states[None, :, :-1, 2:]
    accel = (states[None, :, 1:, 2:] - v) / dt
    pos = p + v * t + 0.5 * accel * t**2  # (samples, N, T, 2)
    n = problem.n_agents
    sep = min(
        (np.linalg.norm(pos[:, i] - pos[:, j], axis=-1).min() for i in range(n) for j in range(i + 1, n)),
        default=np.inf,
    )
    clear = min(
        (np.linalg.norm(pos - np.asarray(o.center), axis=-1).min() - o.radius for o in problem.obstacles),
        default=np.inf,
    )
    return float(sep), float(clear)


def check_inter_sample_draw(data: dict, variant: str) -> str:
    """The inter-sample option on one draw; returns ``"refused"``, ``"ok"`` or ``"not solved"``."""
    try:
        problem = build(data)
    except planners.ValidationError as exc:
        assert exc.field
        return "refused"
    outcome = planners.run(problem, data["multipliers"], variant, inter_sample_safety=True)
    event(f"inter-sample {variant} {outcome.status.value}")
    check_outcome(problem, outcome)
    if outcome.status in (planners.Status.OK, planners.Status.PIVOT_FAILED):
        r = problem.radius
        assert outcome.safety.continuous
        assert outcome.safety.min_separation_certified >= 2 * r - TOL
        assert outcome.safety.min_obstacle_clearance_certified >= r - TOL
        sep, clear = dense_min_distance(problem, outcome.states)
        assert sep >= 2 * r - TOL and clear >= r - TOL
    return "ok" if outcome.ok else "not solved"


def test_inter_sample_option_is_certified():
    tally: Counter = Counter()

    @INTER_SAMPLE_SETTINGS
    @given(scenario_draws(max_agents=3), st.sampled_from(["P3", "P4", "P5"]))
    @example(VALID, "P4")
    def every_draw(data, variant):
        tally[check_inter_sample_draw(data, variant)] += 1

    every_draw()
    assert_enough_solved(tally)
