"""Bad input raises planners.ValidationError whose ``.field`` names the offending field
(docs/design.md#determinism-and-errors).

Every check here is pure validation: no solver runs (``planners.run`` validates before solving).

Over 350 lines: one case per validated field of the problem, the options and the multipliers.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from conftest import make_agent

import planners
from planners import scenarios


def nominal_dict() -> dict:
    return planners.problem_to_dict(scenarios.get("paper-nominal"))


def nominal_with(index: int, **changes) -> planners.Problem:
    """The nominal problem rebuilt through its dict with agent ``index`` changed."""
    data = nominal_dict()
    data["agents"][index].update(changes)
    return planners.problem_from_dict(data)


def assert_field(excinfo, field: str) -> None:
    assert isinstance(excinfo.value, planners.ValidationError)
    assert excinfo.value.field == field, f"field {excinfo.value.field!r} != {field!r} ({excinfo.value})"
    assert excinfo.value.reason, "the error must give a reason"
    assert str(excinfo.value).startswith(field)


# -- Problem construction ----------------------------------------------------------------------------
def test_nominal_problem_is_valid():
    """The reference problem itself validates (guards the negative tests below against false positives)."""
    problem = scenarios.get("paper-nominal")
    assert problem.n_agents == 3
    assert problem.horizon == 220


def test_overlapping_starts_name_first_agent_x0():
    """Two starts closer than 2r + delta: field ``agents[0].x0``, reason names the other agent."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Problem(agents=(make_agent([0.0, 0.0], [10.0, 0.0], 30), make_agent([0.0, 0.5], [10.0, 5.0], 30)))
    assert_field(excinfo, "agents[0].x0")
    assert "agents[1].x0" in excinfo.value.reason


def test_starts_exactly_at_minimum_gap_are_accepted():
    """The overlap check uses ``2r + delta``: a start gap just above it passes, just below fails."""
    gap = 2 * 0.3 + 1e-3
    planners.Problem(agents=(make_agent([0, 0], [10, 0], 30), make_agent([0, gap + 1e-9], [10, 5], 30)))
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Problem(agents=(make_agent([0, 0], [10, 0], 30), make_agent([0, gap - 1e-6], [10, 5], 30)))
    assert_field(excinfo, "agents[0].x0")


def test_overlapping_goals_name_goal():
    """Two goals overlapping: field ``agents[i].goal`` of the lower index."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Problem(
            agents=(
                make_agent([0, 0], [10, 0], 30),
                make_agent([0, 5], [10, 5], 30),
                make_agent([0, -5], [10, 5.2], 30),
            )
        )
    assert_field(excinfo, "agents[1].goal")


@pytest.mark.parametrize("index", [0, 1, 2])
def test_goal_inside_tunnel_wall(index):
    """A goal inside a wall (inflated by r) of the nominal tunnel: field ``agents[i].goal``."""
    with pytest.raises(planners.ValidationError) as excinfo:
        nominal_with(index, goal=[0.0, 5.0, 0.0, 0.0])
    assert_field(excinfo, f"agents[{index}].goal")
    assert "obstacles[0]" in excinfo.value.reason


def test_goal_grazing_wall_within_radius_is_rejected():
    """The wall check inflates by the agent radius: 0.2 m from the wall surface (< r) is inside."""
    with pytest.raises(planners.ValidationError) as excinfo:
        nominal_with(1, goal=[0.0, -0.3, 0.0, 0.0])  # wall at (0, -5.5), rho 5: surface at y = -0.5
    assert_field(excinfo, "agents[1].goal")


def test_start_inside_wall():
    """A start inside a wall: field ``agents[i].x0``."""
    with pytest.raises(planners.ValidationError) as excinfo:
        nominal_with(2, x0=[1.0, -6.0, 0.0, 0.0])
    assert_field(excinfo, "agents[2].x0")


@pytest.mark.parametrize("index", [0, 2])
def test_landing_time_too_short_for_speed_bound(index):
    """80 m in 7 s needs 11.4 m/s > v_max = 10.5: field ``agents[i].landing_step``."""
    with pytest.raises(planners.ValidationError) as excinfo:
        nominal_with(index, landing_step=70)
    assert_field(excinfo, f"agents[{index}].landing_step")
    assert "v_max" in excinfo.value.reason


def test_landing_time_just_reachable_is_accepted():
    """80 m in 7.7 s (10.39 m/s <= 10.5) passes the speed check."""
    assert nominal_with(0, landing_step=77).agents[0].landing_step == 77


@pytest.mark.parametrize("name", ["Q", "Qf"])
def test_non_psd_state_weight(name):
    """A negative eigenvalue in Q or Qf: the field names the matrix."""
    bad = np.diag([1.0, -1.0, 1.0, 1.0])
    kwargs = dict(x0=[0, 0, 0, 0], goal=[1, 0, 0, 0], landing_step=10, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2))
    kwargs[name] = bad
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(**kwargs)
    assert name in excinfo.value.field
    assert "semidefinite" in excinfo.value.reason


def test_non_psd_control_weight():
    """A non-PSD R (symmetric, eigenvalues 3 and -1): field contains ``R``."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(
            x0=[0, 0, 0, 0], goal=[1, 0, 0, 0], landing_step=10, Q=np.eye(4), Qf=np.eye(4), R=[[1.0, 2.0], [2.0, 1.0]]
        )
    assert "R" in excinfo.value.field
    assert "semidefinite" in excinfo.value.reason


def test_psd_but_singular_weight_is_accepted():
    """PSD with a zero eigenvalue (no velocity weight) is a valid type."""
    agent = planners.AgentSpec(
        x0=[0, 0, 0, 0], goal=[1, 0, 0, 0], landing_step=10, Q=np.diag([1, 1, 0, 0]), Qf=np.eye(4), R=np.eye(2)
    )
    assert agent.Q[2, 2] == 0.0


@pytest.mark.parametrize("name", ["Q", "R"])
def test_non_symmetric_matrix(name):
    """An asymmetric weight is rejected as such, not silently symmetrised."""
    Q, R = np.eye(4), np.eye(2)
    if name == "Q":
        Q = Q.copy()
        Q[0, 1] = 0.5
    else:
        R = np.array([[1.0, 0.3], [0.0, 1.0]])
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(x0=[0, 0, 0, 0], goal=[1, 0, 0, 0], landing_step=10, Q=Q, Qf=np.eye(4), R=R)
    assert name in excinfo.value.field
    assert "symmetric" in excinfo.value.reason


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_start(bad):
    """NaN or inf in x0: field ``x0``; inside a Problem built from a dict, ``agents[i].x0``."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(
            x0=[bad, 0, 0, 0], goal=[1, 0, 0, 0], landing_step=10, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2)
        )
    assert excinfo.value.field == "x0"
    with pytest.raises(planners.ValidationError) as excinfo:
        nominal_with(1, x0=[40.0, bad, 0.0, 0.0])
    assert_field(excinfo, "agents[1].x0")


def test_wrong_shape_start():
    """x0 with 3 entries: field ``x0``, reason gives the shapes."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(x0=[0, 0, 0], goal=[1, 0, 0, 0], landing_step=10, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2))
    assert excinfo.value.field == "x0"
    assert "(4,)" in excinfo.value.reason


def test_goal_with_nonzero_velocity():
    """The goal is a rest state: nonzero goal velocity is rejected with field ``goal``."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(
            x0=[0, 0, 0, 0], goal=[1, 0, 0.5, 0], landing_step=10, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2)
        )
    assert excinfo.value.field == "goal"
    with pytest.raises(planners.ValidationError) as excinfo:
        nominal_with(0, goal=[-40.0, -2.0, 0.0, -0.1])
    assert_field(excinfo, "agents[0].goal")


def test_start_velocity_above_bound():
    """A start velocity above v_max cannot be a state of the dynamics: ``agents[i].x0``."""
    with pytest.raises(planners.ValidationError) as excinfo:
        nominal_with(1, x0=[40.0, 0.0, -11.0, 0.0])
    assert_field(excinfo, "agents[1].x0")


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "20"])
def test_bad_landing_step_type(bad):
    """landing_step must be an integer >= 1 (bool and float are rejected)."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(x0=[0, 0, 0, 0], goal=[1, 0, 0, 0], landing_step=bad, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2))
    assert excinfo.value.field == "landing_step"


@pytest.mark.parametrize(("name", "value"), [("dt", 0.0), ("v_max", -1.0), ("u_max", math.nan), ("dt", math.inf)])
def test_bad_dynamics(name, value):
    """Non-positive or non-finite dynamics parameters name the parameter."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Dynamics(**{name: value})
    assert excinfo.value.field == name


@pytest.mark.parametrize(("name", "value"), [("radius", 0.0), ("radius", math.nan), ("separation_margin", -1e-3)])
def test_bad_problem_scalars(name, value):
    """radius must be positive and finite, separation_margin >= 0."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Problem(agents=(make_agent([0, 0], [10, 0], 30),), **{name: value})
    assert excinfo.value.field == name


def test_horizon_shorter_than_landing_rejected():
    """A pinned horizon below the latest landing step is rejected with field ``horizon_steps``."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Problem(agents=(make_agent([0, 0], [10, 0], 30),), horizon_steps=29)
    assert excinfo.value.field == "horizon_steps"


def test_empty_problem_rejected():
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Problem(agents=())
    assert excinfo.value.field == "agents"


def test_problem_is_frozen():
    """Problems are immutable: validated data cannot be changed afterwards."""
    problem = scenarios.get("paper-nominal")
    with pytest.raises(AttributeError):
        problem.radius = 1.0
    with pytest.raises(ValueError):
        problem.agents[0].x0[0] = 0.0


# -- planners.run arguments ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "multipliers",
    [
        [1.0, 0.0, 1.0],
        [1.0, -2.0, 1.0],
        [1.0, math.nan, 1.0],
        [1.0, math.inf, 1.0],
        [1.0, 1.0],
        [1.0, 1.0, 1.0, 1.0],
        [[1.0, 1.0], [1.0, 0.0], [1.0, 1.0]],
        np.ones((3, 3)),
        ["a", 1.0, 1.0],
    ],
    ids=["zero", "negative", "nan", "inf", "too-few", "too-many", "per-term-zero", "bad-shape", "non-numeric"],
)
def test_bad_multipliers(multipliers):
    """Non-positive, NaN, inf, wrongly counted or shaped multipliers: field ``multipliers``, before any solve."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.run(scenarios.get("paper-nominal"), multipliers, "P4")
    assert_field(excinfo, "multipliers")


def test_non_positive_multiplier_names_the_agent():
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.run(scenarios.get("paper-nominal"), [(1.0, 1.0), (-2.0, -2.0), (3.0, 0.0)], "P4")
    assert excinfo.value.reason == "must be positive, got agent 1: -2, agent 2: (3, 0) (0-based)"


def test_unknown_variant():
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.run(scenarios.get("paper-nominal"), [1, 1, 1], "P7")
    assert_field(excinfo, "variant")
    assert "P4" in excinfo.value.reason


def test_unknown_option_name():
    """An unknown keyword option is an error naming that option (not silently ignored)."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.run(scenarios.get("paper-nominal"), [1, 1, 1], "P4", pivot_mode="best")
    assert_field(excinfo, "pivot_mode")


@pytest.mark.parametrize(
    ("name", "value"),
    [("pivot", "worst"), ("loo_guess", "warm"), ("qp_backend", "osqp"), ("bounded_mixing", "yes"), ("tie_break", -1.0)],
)
def test_bad_option_value(name, value):
    """A known option with a bad value names the option."""
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.run(scenarios.get("paper-nominal"), [1, 1, 1], "P4", **{name: value})
    assert_field(excinfo, name)


def test_run_rejects_non_problem():
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.run(nominal_dict(), [1, 1, 1], "P4")
    assert_field(excinfo, "problem")


# -- problem_from_dict ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("path", "field"),
    [
        (("agents", 0, "goal"), "agents[0].goal"),
        (("agents", 2, "landing_step"), "agents[2].landing_step"),
        (("agents", 1, "R"), "agents[1].R"),
        (("agents",), "agents"),
        (("obstacles", 1, "center"), "obstacles[1].center"),
    ],
)
def test_from_dict_missing_field(path, field):
    """A missing required field is named with its full path."""
    data = nominal_dict()
    target = data
    for key in path[:-1]:
        target = target[key]
    del target[path[-1]]
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, field)
    assert "missing" in excinfo.value.reason


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("Q", [22.5, -1.0, 60.0, 60.0], "semidefinite"),
        ("Q", [[1.0, 0.0], [0.0, 1.0]], "shape"),
        ("Qf", [[1.0, 2.0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "symmetric"),
        ("R", [1.0, -1.0], "semidefinite"),
        ("x0", [40.0, 0.0, 0.0], "shape"),
    ],
)
def test_from_dict_bad_agent_field(name, value, reason):
    """A bad matrix or vector of agent 1 names ``agents[1].<field>``."""
    data = nominal_dict()
    data["agents"][1][name] = value
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, f"agents[1].{name}")
    assert reason in excinfo.value.reason


def test_from_dict_diagonal_shorthand_and_default_qf():
    """A list of diagonal entries is accepted for a matrix; a missing Qf defaults to Q (documented)."""
    data = nominal_dict()
    data["agents"][0]["Q"] = [1.0, 2.0, 3.0, 4.0]
    del data["agents"][0]["Qf"]
    problem = planners.problem_from_dict(data)
    np.testing.assert_array_equal(problem.agents[0].Q, np.diag([1.0, 2.0, 3.0, 4.0]))
    np.testing.assert_array_equal(problem.agents[0].Qf, problem.agents[0].Q)


def test_from_dict_bad_obstacle_radius():
    data = nominal_dict()
    data["obstacles"][0]["radius"] = -1.0
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, "obstacles[0].radius")


def test_from_dict_rejects_non_mapping():
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict([1, 2, 3])
    assert_field(excinfo, "scenario")


def test_from_dict_does_not_mutate_input():
    data = nominal_dict()
    snapshot = copy.deepcopy(data)
    planners.problem_from_dict(data)
    assert data == snapshot


# -- non-numeric input names the field too -------------------------------------------------
@pytest.mark.parametrize("value", ["heavy", [[1.0, 0.0], [0.0]]], ids=["string", "ragged"])
def test_from_dict_non_numeric_matrix_names_field(value):
    """A non-numeric or ragged Q must give ValidationError(field='agents[1].Q'), not a bare ValueError."""
    data = nominal_dict()
    data["agents"][1]["Q"] = value
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, "agents[1].Q")


@pytest.mark.parametrize(("where", "field"), [("obstacle", "obstacles[0].radius"), ("problem", "radius")])
def test_from_dict_non_numeric_radius_names_field(where, field):
    """A string radius (obstacle or agent disc) must give ValidationError naming the field."""
    data = nominal_dict()
    if where == "obstacle":
        data["obstacles"][0]["radius"] = "five"
    else:
        data["radius"] = "small"
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, field)


def test_non_numeric_tie_break_names_field():
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.run(scenarios.get("paper-nominal"), [1, 1, 1], "P4", tie_break="tiny")
    assert_field(excinfo, "tie_break")


# -- every number has a range, checked before any arithmetic ------------------------------------------
#: the ends of each range, accepted, and a number just beyond (or far beyond) it, refused
DYNAMICS_EDGES = {"dt": (1e-3, 60.0), "v_max": (1e-9, 1e3), "u_max": (1e-9, 1e3)}
DYNAMICS_BEYOND = [("dt", 9e-4), ("dt", 61.0), ("v_max", 1.0001e3), ("v_max", 1e308), ("u_max", 1e308)]
PROBLEM_EDGES = {"radius": (1e-9, 1e3), "separation_margin": (0.0, 1e3)}
PROBLEM_BEYOND = [("radius", 1e308), ("radius", 1001.0), ("separation_margin", 2e3)]


@pytest.mark.parametrize("name", sorted(DYNAMICS_EDGES))
def test_dynamics_at_the_ends_of_their_ranges_are_accepted(name):
    for value in DYNAMICS_EDGES[name]:
        assert getattr(planners.Dynamics(**{name: value}), name) == value


@pytest.mark.parametrize(("name", "value"), DYNAMICS_BEYOND)
def test_dynamics_beyond_their_ranges_name_the_field(name, value):
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Dynamics(**{name: value})
    assert_field(excinfo, name)
    assert "must be" in excinfo.value.reason


@pytest.mark.parametrize("name", sorted(PROBLEM_EDGES))
def test_problem_scalars_at_the_ends_of_their_ranges_are_accepted(name):
    agents = (make_agent([0, 0], [10, 0], 30),)
    for value in PROBLEM_EDGES[name]:
        assert getattr(planners.Problem(agents=agents, **{name: value}), name) == value


@pytest.mark.parametrize(("name", "value"), PROBLEM_BEYOND)
def test_problem_scalars_beyond_their_ranges_name_the_field(name, value):
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Problem(agents=(make_agent([0, 0], [10, 0], 30),), **{name: value})
    assert_field(excinfo, name)


@pytest.mark.parametrize("name", ["x0", "goal"])
@pytest.mark.parametrize("value", [1e6 + 1.0, -1e308, 1.7976931348623157e308])
def test_positions_beyond_the_range_name_the_field(name, value):
    """Beyond ``POSITION_LIMIT`` (1e6 m) a start or goal is refused before any arithmetic: 1e308 once
    overflowed in the cost bound (``OverflowError`` out of ``Problem``)."""
    points = {"x0": [0.0, 0.0, 0.0, 0.0], "goal": [1.0, 0.0, 0.0, 0.0]}
    points[name] = [0.0, value, 0.0, 0.0]
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec(landing_step=30, Q=np.eye(4), Qf=np.eye(4), R=np.eye(2), **points)
    assert_field(excinfo, name)
    assert "POSITION_LIMIT" in excinfo.value.reason


def test_positions_at_the_edge_of_the_range_are_accepted():
    limit = planners.problem.POSITION_LIMIT
    agent = make_agent([limit, -limit], [limit - 10.0, -limit], 30)
    assert planners.Problem(agents=(agent,)).agents[0].x0[0] == limit


def test_start_velocity_beyond_the_range_names_x0():
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.AgentSpec([0, 0, 1e300, 0], [1, 0, 0, 0], 30, np.eye(4), np.eye(4), np.eye(2))
    assert_field(excinfo, "x0")
    assert "SPEED_LIMIT" in excinfo.value.reason


@pytest.mark.parametrize(("center", "radius", "field"), [((2e6, 0.0), 1.0, "center"), ((0.0, 0.0), 1e7, "radius")])
def test_obstacles_beyond_the_range_name_the_field(center, radius, field):
    data = nominal_dict()
    data["obstacles"][0] = {"center": list(center), "radius": radius}
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, f"obstacles[0].{field}")


def test_a_boolean_horizon_is_refused():
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.Problem(agents=(make_agent([0, 0], [1, 0], 1),), horizon_steps=True)
    assert_field(excinfo, "horizon_steps")


# -- unknown keys ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("where", "wrong", "field", "nearest"),
    [
        ((), "vmax", "vmax", "v_max"),
        ((), "separation_margn", "separation_margn", "separation_margin"),
        ((), "horizon_stepz", "horizon_stepz", "horizon_steps"),
        ((), "DT", "DT", "dt"),
        (("agents", 2), "qf", "agents[2].qf", "Qf"),
        (("agents", 0), "refrence", "agents[0].refrence", "reference"),
        (("obstacles", 1), "radious", "obstacles[1].radious", "radius"),
    ],
)
def test_an_unknown_key_names_itself_and_the_nearest_known_one(where, wrong, field, nearest):
    data = nominal_dict()
    target = data
    for key in where:
        target = target[key]
    target[wrong] = 1.0
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, field)
    assert excinfo.value.reason == f"unknown key; did you mean {nearest!r}?"


def test_an_unknown_key_of_a_reference_is_named_too():
    data = nominal_dict()
    data["agents"][1]["reference"] = {"Q": [1, 1, 1, 1], "R": [1, 1], "Rf": [1, 1]}
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, "agents[1].reference.Rf")


def test_a_key_with_nothing_near_lists_the_known_keys():
    data = {**nominal_dict(), "wind": [3.0, 0.0]}
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert_field(excinfo, "wind")
    assert excinfo.value.reason.startswith("unknown key; expected one of name, dt, radius, v_max")


def test_unknown_keys_can_be_allowed_explicitly():
    """A dictionary with data of its own beside the scenario's (the documented option), read as if the
    extra keys were not there."""
    data = nominal_dict()
    extended = {**data, "comment": "made by hand", "agents": [{**a, "label": i} for i, a in enumerate(data["agents"])]}
    problem = planners.problem_from_dict(extended, allow_unknown_keys=True)
    assert planners.problem_to_dict(problem) == planners.problem_to_dict(planners.problem_from_dict(data))
