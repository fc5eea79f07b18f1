"""Scenarios (docs/design.md#scenarios): the paper's nominal data, the scaling family, the Monte Carlo
sampler and scenario files. No solver runs here."""

from __future__ import annotations

import json

import numpy as np
import pytest

import planners
from planners import scenarios

NOMINAL_Q = np.diag([22.5, 22.5, 60.0, 60.0])


def as_dict(problem: planners.Problem) -> dict:
    return planners.problem_to_dict(problem)


def same_except_name(a: planners.Problem, b: planners.Problem) -> bool:
    da, db = as_dict(a), as_dict(b)
    da.pop("name"), db.pop("name")
    return da == db


# -- paper-nominal ---------------------------------------------------------------------------------------
def test_nominal_dynamics_and_radius():
    problem = scenarios.get("paper-nominal")
    assert problem.dynamics.dt == 0.1
    assert problem.dynamics.v_max == 10.5
    assert problem.dynamics.u_max == 22.5
    assert problem.radius == 0.3
    assert problem.n_agents == 3
    assert problem.name == "paper-nominal"


def test_nominal_agents():
    problem = scenarios.get("paper-nominal")
    starts = [[40, 2, 0, 0], [40, 0, 0, 0], [40, -2, 0, 0]]
    goals = [[-40, -2, 0, 0], [-40, 0, 0, 0], [-40, 2, 0, 0]]
    for agent, x0, goal, step in zip(problem.agents, starts, goals, (220, 200, 180), strict=True):
        np.testing.assert_array_equal(agent.x0, x0)
        np.testing.assert_array_equal(agent.goal, goal)
        assert agent.landing_step == step
        np.testing.assert_array_equal(agent.Q, NOMINAL_Q)
        np.testing.assert_array_equal(agent.Qf, NOMINAL_Q)  # assumed Qf = Q
        np.testing.assert_array_equal(agent.R, np.eye(2))
    assert problem.horizon == 220


def test_nominal_tunnel():
    """Two 5 m disc walls at (0, +-5.5): an opening of half-width 0.5 m at x = 0 (single file for r = 0.3)."""
    problem = scenarios.get("paper-nominal")
    centers = sorted(tuple(o.center.tolist()) for o in problem.obstacles)
    assert centers == [(0.0, -5.5), (0.0, 5.5)]
    assert [o.radius for o in problem.obstacles] == [5.0, 5.0]
    half_opening = min(abs(o.center[1]) - o.radius for o in problem.obstacles)
    assert half_opening == pytest.approx(0.5)
    # single file: two agents side by side (2 * 2r) do not fit through the opening (2 * 0.5)
    assert 2 * (2 * problem.radius) > 2 * half_opening > 2 * problem.radius


def test_nominal_misreport():
    assert scenarios.NOMINAL_MISREPORTER == 2
    assert scenarios.NOMINAL_MISREPORT == 100.0
    assert scenarios.nominal_multipliers() == [1.0, 1.0, 100.0]


# -- paper-scaling ---------------------------------------------------------------------------------------
def test_scaling_three_is_nominal():
    assert as_dict(scenarios.paper_scaling(3)) == as_dict(scenarios.get("paper-nominal"))
    assert as_dict(scenarios.get("paper-scaling", n_agents=3)) == as_dict(scenarios.get("paper-nominal"))


@pytest.mark.parametrize("n", range(2, 11))
def test_scaling_family_validates(n):
    problem = scenarios.paper_scaling(n)
    assert isinstance(problem, planners.Problem)
    assert problem.n_agents == n
    assert [a.landing_step for a in problem.agents] == [180 + 20 * (n - 1 - i) for i in range(n)]
    ys = [a.x0[1] for a in problem.agents]
    assert ys == sorted(ys, reverse=True) and sum(ys) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(np.diff(ys), -2.0)
    assert [a.goal[1] for a in problem.agents] == [-y for y in ys]  # y order reversed
    # the numbered alias gives the same problem
    assert as_dict(scenarios.get(f"paper-scaling-{n}")) == as_dict(problem)
    # a round trip through the dict re-runs every validation
    assert as_dict(planners.problem_from_dict(as_dict(problem))) == as_dict(problem)


@pytest.mark.parametrize("bad", [0, -1, 2.5, "3"])
def test_scaling_rejects_bad_n(bad):
    with pytest.raises(planners.ValidationError) as excinfo:
        scenarios.paper_scaling(bad)
    assert excinfo.value.field == "n_agents"


# -- paper-montecarlo ------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 7, 12345])
def test_sample_is_deterministic_per_seed(seed):
    a = scenarios.sample(np.random.default_rng(seed))
    b = scenarios.sample(np.random.default_rng(seed))
    assert as_dict(a) == as_dict(b)
    assert as_dict(scenarios.get("paper-montecarlo", seed=seed)) == as_dict(a)


def test_different_seeds_differ():
    draws = {json.dumps(as_dict(scenarios.sample(np.random.default_rng(s)))) for s in range(5)}
    assert len(draws) == 5


@pytest.mark.parametrize("seed", range(20))
def test_sample_within_paper_ranges(seed):
    problem = scenarios.sample(np.random.default_rng(seed))
    assert problem.n_agents == 3 and problem.name == "paper-montecarlo"
    assert [a.landing_step for a in problem.agents] == [220, 200, 180]
    assert as_dict(problem)["obstacles"] == as_dict(scenarios.get("paper-nominal"))["obstacles"]
    for agent in problem.agents:
        assert 30.0 <= agent.x0[0] <= 50.0
        assert -50.0 <= agent.goal[0] <= -30.0
        assert -4.0 <= agent.x0[1] <= 4.0 and -4.0 <= agent.goal[1] <= 4.0
        assert np.all(np.abs(agent.x0[2:]) <= 0.5)
        np.testing.assert_array_equal(agent.goal[2:], 0.0)
        scale = agent.Q[0, 0] / NOMINAL_Q[0, 0]
        assert 1.0 <= scale <= 50.0
        # one scale for all three matrices
        np.testing.assert_allclose(agent.Q, scale * NOMINAL_Q, rtol=1e-12)
        np.testing.assert_allclose(agent.Qf, scale * NOMINAL_Q, rtol=1e-12)
        np.testing.assert_allclose(agent.R, scale * np.eye(2), rtol=1e-12)
    # valid: no overlapping starts or goals (2r + delta), re-checked here independently
    min_gap = 2 * problem.radius + problem.separation_margin
    for label in ("x0", "goal"):
        pts = np.array([getattr(a, label)[:2] for a in problem.agents])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)[np.triu_indices(3, 1)]
        assert d.min() >= min_gap


def test_sample_n_agents():
    problem = scenarios.sample(np.random.default_rng(3), n_agents=5)
    assert problem.n_agents == 5
    assert [a.landing_step for a in problem.agents] == scenarios.landing_steps(5)


def test_sample_rejects_non_generator():
    with pytest.raises(planners.ValidationError) as excinfo:
        scenarios.sample(42)
    assert excinfo.value.field == "rng"


def test_sample_misreporter_uniform_index():
    rng = np.random.default_rng(0)
    picks = {scenarios.sample_misreporter(rng) for _ in range(200)}
    assert picks == {0, 1, 2}


# -- files -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".json", ".yaml", ".yml"])
@pytest.mark.parametrize("name", ["paper-nominal", "compact", "paper-montecarlo"])
def test_save_load_round_trip(tmp_path, name, suffix):
    problem = scenarios.get(name)
    path = scenarios.save(problem, tmp_path / "sub" / f"scenario{suffix}")
    assert path.is_file()
    loaded = scenarios.load(path)
    assert as_dict(loaded) == as_dict(problem)
    assert as_dict(scenarios.get(str(path))) == as_dict(problem)


def test_saved_json_has_scenario_fields(tmp_path):
    path = scenarios.save(scenarios.get("paper-nominal"), tmp_path / "s.json")
    data = json.loads(path.read_text())
    assert {"dt", "radius", "v_max", "u_max", "obstacles", "agents"} <= set(data)
    assert data["obstacles"][0].keys() >= {"center", "radius"}
    assert data["agents"][0].keys() >= {"x0", "goal", "landing_step", "Q", "Qf", "R"}


def test_yaml_file_is_plain_yaml(tmp_path):
    yaml = pytest.importorskip("yaml")
    path = scenarios.save(scenarios.get("compact"), tmp_path / "s.yaml")
    data = yaml.safe_load(path.read_text())
    assert data == as_dict(scenarios.get("compact"))


def test_hand_written_yaml_with_diagonal_weights(tmp_path):
    """A researcher writes diagonals and leaves out Qf (defaults to Q)."""
    text = """
dt: 0.1
radius: 0.3
v_max: 10.5
u_max: 22.5
obstacles:
  - {center: [0.0, 5.5], radius: 5.0}
  - {center: [0.0, -5.5], radius: 5.0}
agents:
  - {x0: [40, 2, 0, 0], goal: [-40, -2, 0, 0], landing_step: 220, Q: [22.5, 22.5, 60, 60], R: [1, 1]}
  - {x0: [40, 0, 0, 0], goal: [-40, 0, 0, 0], landing_step: 200, Q: [22.5, 22.5, 60, 60], R: [1, 1]}
  - {x0: [40, -2, 0, 0], goal: [-40, 2, 0, 0], landing_step: 180, Q: [22.5, 22.5, 60, 60], R: [1, 1]}
"""
    path = tmp_path / "hand.yaml"
    path.write_text(text)
    assert same_except_name(scenarios.load(path), scenarios.get("paper-nominal"))


# -- errors ----------------------------------------------------------------------------------------------
def test_unknown_name_is_a_clear_error():
    with pytest.raises(planners.ValidationError) as excinfo:
        scenarios.get("paper-nomnial")
    assert excinfo.value.field == "scenario"
    message = str(excinfo.value)
    assert "paper-nomnial" in message and "paper-nominal" in message  # names the bad and the known ones


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(planners.ValidationError) as excinfo:
        scenarios.get(str(tmp_path / "nope.json"))
    assert excinfo.value.field == "scenario" and "not found" in excinfo.value.reason


def test_invalid_json_file_is_a_clear_error(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    with pytest.raises(planners.ValidationError) as excinfo:
        scenarios.load(path)
    assert excinfo.value.field == "scenario" and "not valid JSON" in excinfo.value.reason


def test_invalid_scenario_file_names_the_field(tmp_path):
    data = as_dict(scenarios.get("paper-nominal"))
    data["agents"][1]["goal"] = [0.0, 5.0, 0.0, 0.0]  # inside the upper wall
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(planners.ValidationError) as excinfo:
        scenarios.load(path)
    assert excinfo.value.field == "agents[1].goal"


@pytest.mark.parametrize(
    "name, kwargs, field",
    [
        ("paper-nominal", {"n_agents": 4}, "n_agents"),
        ("paper-scaling", {"seed": 1}, "seed"),
        ("compact", {"horizon": 9}, "horizon"),
    ],
)
def test_argument_a_scenario_does_not_take_is_a_clear_error(name, kwargs, field):
    """``paper-nominal`` fixes its three agents: ``n_agents=4`` is an error naming the field, not a TypeError."""
    with pytest.raises(planners.ValidationError) as excinfo:
        scenarios.get(name, **kwargs)
    assert excinfo.value.field == field and name in excinfo.value.reason


def test_a_scenario_file_takes_no_arguments(tmp_path):
    path = tmp_path / "s.json"
    scenarios.save(scenarios.get("compact"), path)
    assert scenarios.get(path).n_agents == 2
    with pytest.raises(planners.ValidationError) as excinfo:
        scenarios.get(path, n_agents=3)
    assert excinfo.value.field == "n_agents"


@pytest.mark.parametrize("seed", [-1, 1.5, True, "0"])
def test_a_bad_seed_is_a_clear_error(seed):
    """numpy's own error for ``default_rng(-1)`` names no field; every seeded scenario names ``seed``."""
    for make in (
        lambda: scenarios.montecarlo_case(seed),
        lambda: scenarios.get("paper-montecarlo", seed=seed),
        lambda: scenarios.get_stream("compact-stream", seed=seed),
    ):
        with pytest.raises(planners.ValidationError) as excinfo:
            make()
        assert excinfo.value.field == "seed"


def test_names_lists_the_registry():
    assert set(scenarios.names()) >= {"paper-nominal", "paper-montecarlo", "paper-scaling", "compact"}
