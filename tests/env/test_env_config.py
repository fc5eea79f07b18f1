"""The environment configuration and the action codec (no mechanism runs here).

Bad config values raise planners.ValidationError naming the field (docs/design.md#determinism-and-errors); the
documented defaults are what the environment uses; actions and report multipliers map both ways.

Over 350 lines: one short test per config key and per codec direction (a table of cases).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import aam_vcg_env
import planners
from aam_vcg_env import config as config_module
from aam_vcg_env.actions import ActionCodec
from aam_vcg_env.config import default_config, make_config
from aam_vcg_env.outcome_cache import problem_fingerprint
from aam_vcg_env.rewards import ScaledUtilityReward, TruthfulGainReward, UtilityReward
from planners.scenarios import compact

GRID = tuple(float(v) for v in np.logspace(-2, 2, 9))


def assert_field(excinfo, field: str) -> None:
    error = excinfo.value
    assert isinstance(error, planners.ValidationError), f"{type(error).__name__}: {error}"
    assert error.field == field, f"field {error.field!r} != {field!r} ({error})"
    assert error.reason
    assert str(error).startswith(field)


# -- validation -------------------------------------------------------------------------------------
BAD_CONFIGS = [
    ({"no_such_key": 1}, "no_such_key"),
    ({"variant": "P9"}, "variant"),
    ({"variant": "p4"}, "variant"),
    ({"variant": None}, "variant"),
    ({"action_type": "box"}, "action_type"),
    ({"report": "matrix"}, "report"),
    ({"reward_mode": "regret"}, "reward_mode"),
    ({"reward_mode": None}, "reward_mode"),
    ({"render_mode": "video"}, "render_mode"),
    ({"multiplier_range": (100.0, 0.01)}, "multiplier_range"),
    ({"multiplier_range": (1.0, 1.0)}, "multiplier_range"),
    ({"multiplier_range": (0.0, 10.0)}, "multiplier_range"),
    ({"multiplier_range": (-1.0, 10.0)}, "multiplier_range"),
    ({"multiplier_range": (0.01, float("inf"))}, "multiplier_range"),
    ({"multiplier_range": (float("nan"), 10.0)}, "multiplier_range"),
    ({"multiplier_range": (1.0,)}, "multiplier_range"),
    ({"multiplier_range": (0.1, 1.0, 10.0)}, "multiplier_range"),
    ({"multiplier_range": None}, "multiplier_range"),
    ({"multiplier_range": "0.01,100"}, "multiplier_range"),
    ({"multiplier_grid": (1.0,)}, "multiplier_grid"),
    ({"multiplier_grid": (1.0, 0.5)}, "multiplier_grid"),
    ({"multiplier_grid": (0.0, 1.0)}, "multiplier_grid"),
    ({"multiplier_grid": (1.0, float("nan"))}, "multiplier_grid"),
    ({"rounds": 0}, "rounds"),
    ({"rounds": -2}, "rounds"),
    ({"rounds": 2.0}, "rounds"),
    ({"rounds": True}, "rounds"),
    ({"rounds": "3"}, "rounds"),
    ({"rounds": None}, "rounds"),
    ({"n_agents": 0}, "n_agents"),
    ({"n_agents": 2.5}, "n_agents"),
    ({"n_agents": True}, "n_agents"),
    ({"failure_utility": float("nan")}, "failure_utility"),
    ({"failure_utility": float("-inf")}, "failure_utility"),
    ({"mechanism_options": [("pivot", "best")]}, "mechanism_options"),
    ({"mechanism_options": {"pivot": "worst"}}, "mechanism_options.pivot"),
    ({"mechanism_options": {"bounded_mixing": "yes"}}, "mechanism_options.bounded_mixing"),
    ({"outcome_cache_size": -1}, "outcome_cache_size"),
    ({"outcome_cache_size": 1.5}, "outcome_cache_size"),
    ({"include_timings": 1}, "include_timings"),
    ({"scenario": 3}, "scenario"),
]


@pytest.mark.parametrize(("overrides", "field"), BAD_CONFIGS, ids=[f"{f}-{i}" for i, (_, f) in enumerate(BAD_CONFIGS)])
def test_bad_config_names_the_field(overrides, field):
    with pytest.raises(planners.ValidationError) as excinfo:
        make_config(overrides)
    assert_field(excinfo, field)
    # the environment validates the same way, before building anything
    with pytest.raises(planners.ValidationError) as excinfo:
        aam_vcg_env.parallel_env(**overrides)
    assert_field(excinfo, field)


def test_unknown_key_lists_the_known_keys():
    with pytest.raises(planners.ValidationError) as excinfo:
        make_config({"rewardmode": "utility"})
    assert_field(excinfo, "rewardmode")
    assert "reward_mode" in excinfo.value.reason


@pytest.mark.parametrize(
    ("overrides", "field"),
    [({"scenario": "no-such-scenario"}, "scenario"), ({"scenario": "compact", "n_agents": -1}, "n_agents")],
)
def test_bad_scenario_is_caught_when_the_env_is_built(overrides, field):
    with pytest.raises(planners.ValidationError) as excinfo:
        aam_vcg_env.parallel_env(**overrides)
    assert_field(excinfo, field)


BUG_CONFIGS = [
    pytest.param(
        {"failure_utility": None},
        "failure_utility",
        id="failure_utility-None",
    ),
    pytest.param(
        {"failure_utility": "low"},
        "failure_utility",
        id="failure_utility-str",
    ),
    pytest.param(
        {"failure_utility": [1.0, 2.0]},
        "failure_utility",
        id="failure_utility-list",
    ),
    pytest.param(
        {"mechanism_options": {"no_such_option": 1}},
        "mechanism_options.no_such_option",
        id="mechanism_options-unknown",
    ),
    pytest.param(
        {"multiplier_grid": (1.0, "ten")},
        "multiplier_grid",
        id="multiplier_grid-str",
    ),
]


@pytest.mark.parametrize(("overrides", "field"), BUG_CONFIGS)
def test_non_numeric_config_values_name_the_field(overrides, field):
    with pytest.raises(planners.ValidationError) as excinfo:
        make_config(overrides)
    assert_field(excinfo, field)


def test_make_config_does_not_alias_the_callers_values():
    options = {"pivot": "best"}
    config = make_config({"mechanism_options": options, "multiplier_grid": [0.5, 1.0, 2.0]})
    options["pivot"] = "pipeline"
    assert config["mechanism_options"] == {"pivot": "best"}
    assert config["multiplier_grid"] == (0.5, 1.0, 2.0)
    assert config["multiplier_range"] == (0.01, 100.0)
    problem = compact(2)
    assert make_config({"scenario": problem})["scenario"] is problem  # a Problem is immutable: kept as is


def test_config_overrides_are_applied():
    env = aam_vcg_env.parallel_env(
        scenario="compact",
        n_agents=3,
        variant="P2",
        action_type="discrete",
        multiplier_grid=(0.5, 1.0, 2.0),
        report="per_term",
        reward_mode="gain",
        rounds=4,
        failure_utility=-2.5,
        mechanism_options={"pivot": "best"},
        outcome_cache_size=3,
        include_timings=True,
    )
    assert env.n_agents == 3 and env.variant == "P2" and env.rounds == 4
    assert env.action_space("agent_0").nvec.tolist() == [3, 3]
    assert isinstance(env.reward_fn, TruthfulGainReward) and env.reward_fn.failure_utility == -2.5
    assert env.mechanism_options == {"pivot": "best"}
    assert env.outcomes.max_size == 3
    assert env.config["include_timings"] is True


# -- defaults -------------------------------------------------------------------------------------------
def test_default_config_values():
    config = default_config()
    assert config == {
        "scenario": "paper-nominal",
        "n_agents": None,
        "variant": "P4",
        "action_type": "continuous",
        "multiplier_range": (0.01, 100.0),
        "multiplier_grid": GRID,
        "report": "scalar",
        "reward_mode": "utility",
        "rounds": 1,
        "failure_utility": -10.0,
        "pivot_failure": "failure",
        "mechanism_options": {},
        "outcome_cache_size": 256,
        "include_timings": False,
        "render_mode": None,
    }
    assert 1.0 in config["multiplier_grid"]
    config["mechanism_options"]["pivot"] = "best"
    assert default_config()["mechanism_options"] == {}, "default_config returns a fresh dict each call"
    assert make_config() == default_config()


def test_every_config_key_is_documented():
    doc = config_module.__doc__
    for key in default_config():
        assert re.search(rf"^``{key}``", doc, flags=re.MULTILINE), f"{key} is not documented in aam_vcg_env.config"
    for documented in (
        'default ``"P4"``',
        "default ``(0.01, 100)``",
        "``logspace(-2, 2, 9)``",
        "default 1",
        "default ``-10``",
        "default False",
    ):
        assert documented in doc


def test_defaults_are_what_the_env_uses():
    """Without arguments the env is the paper's nominal case, P4, continuous scalar reports in [0.01, 100]."""
    env = aam_vcg_env.parallel_env()
    assert env.config == default_config()
    assert env.n_agents == 3 and env.variant == "P4" and env.rounds == 1
    assert problem_fingerprint(env.world) == problem_fingerprint(aam_vcg_env.scenarios.get("paper-nominal"))
    assert env.mechanism_options == {}
    assert env.render_mode is None
    space = env.action_space("agent_0")
    assert space.shape == (1,) and space.low.tolist() == [-1.0] and space.high.tolist() == [1.0]
    assert env.codec.multiplier_range == (0.01, 100.0) and env.codec.grid == GRID
    assert type(env.reward_fn) is UtilityReward and env.reward_fn.failure_utility == -10.0
    assert env.outcomes.max_size == 256
    assert env.codec.to_multiplier([-1.0]).tolist() == [0.01, 0.01]
    assert env.codec.to_multiplier([1.0]).tolist() == [100.0, 100.0]
    # and the discrete default grid is the documented one
    discrete = aam_vcg_env.parallel_env(action_type="discrete")
    assert discrete.action_space("agent_0").n == 9
    assert [float(discrete.codec.to_multiplier(i)[0]) for i in range(9)] == list(GRID)


def test_reward_mode_selects_the_reward_function():
    for mode, cls in (("utility", UtilityReward), ("scaled", ScaledUtilityReward), ("gain", TruthfulGainReward)):
        env = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, reward_mode=mode)
        assert type(env.reward_fn) is cls


@pytest.mark.parametrize(("n_agents", "name"), [(None, "compact-2"), (1, "compact-1"), (4, "compact-4")])
def test_n_agents_selects_the_family_member(n_agents, name):
    env = aam_vcg_env.parallel_env(scenario="compact", n_agents=n_agents)
    assert env.world.name == name
    assert env.possible_agents == [f"agent_{i}" for i in range(env.world.n_agents)]


def test_paper_nominal_with_n_agents_is_the_scaling_family():
    env = aam_vcg_env.parallel_env(n_agents=4)
    assert env.world.name == "paper-scaling-4" and env.n_agents == 4


# -- the action codec ------------------------------------------------------------------------------------
def codec(action_type="continuous", report="scalar", multiplier_range=(0.01, 100.0), grid=GRID) -> ActionCodec:
    return ActionCodec(action_type, report, multiplier_range, grid)


@settings(max_examples=200, deadline=None)
@given(st.floats(-2.0, 2.0, allow_nan=False))
def test_continuous_round_trip_over_the_log_range(exponent):
    lam = 10.0**exponent
    c = codec()
    action = c.to_action(lam)
    assert action.shape == (1,) and action.dtype == np.float32
    assert c.action_type == "continuous" and c.space().contains(action)
    back = c.to_multiplier(action)
    assert back.shape == (2,) and back[0] == back[1]
    assert back[0] == pytest.approx(lam, rel=1e-6)  # the action is float32


@settings(max_examples=100, deadline=None)
@given(
    st.floats(-3.0, 1.0, allow_nan=False),
    st.floats(0.1, 4.0, allow_nan=False),
    st.floats(0.0, 1.0, allow_nan=False),
    st.floats(0.0, 1.0, allow_nan=False),
)
def test_per_term_round_trip_for_any_range(low_exponent, width, u, v):
    lo, hi = 10.0**low_exponent, 10.0 ** (low_exponent + width)
    c = codec(report="per_term", multiplier_range=(lo, hi))
    lam = (10.0 ** (low_exponent + u * width), 10.0 ** (low_exponent + v * width))
    action = c.to_action(lam)
    assert action.shape == (2,) and c.space().contains(action)
    assert c.to_multiplier(action) == pytest.approx(lam, rel=1e-5)


@pytest.mark.parametrize("multiplier_range", [(0.01, 100.0), (0.5, 2.0), (1e-3, 10.0)])
def test_continuous_endpoints_map_to_the_range(multiplier_range):
    c = codec(multiplier_range=multiplier_range)
    lo, hi = multiplier_range
    assert c.to_multiplier([-1.0]) == pytest.approx([lo, lo], rel=1e-12)
    assert c.to_multiplier([1.0]) == pytest.approx([hi, hi], rel=1e-12)
    assert c.to_multiplier([0.0]) == pytest.approx(np.sqrt([lo * hi] * 2), rel=1e-12)  # linear in log lambda
    assert c.to_action(lo).tolist() == [-1.0] and c.to_action(hi).tolist() == [1.0]
    # outside the range the inverse clips to the boundary
    assert c.to_action(lo / 10).tolist() == [-1.0] and c.to_action(hi * 10).tolist() == [1.0]


def test_truthful_continuous_action_is_exactly_one():
    c = codec()
    assert c.to_action(1.0).tolist() == [0.0]
    assert c.to_multiplier(c.to_action(1.0)).tolist() == [1.0, 1.0]


@pytest.mark.parametrize("report", ["scalar", "per_term"])
def test_grid_points_round_trip_exactly(report):
    discrete = codec("discrete", report)
    continuous = codec("continuous", report)
    for index, lam in enumerate(GRID):
        action = discrete.to_action(lam)
        if report == "scalar":
            assert action == index and isinstance(action, int)
        else:
            assert action.tolist() == [index, index]
        assert discrete.space().contains(action if report == "per_term" else np.int64(action))
        assert discrete.to_multiplier(action).tolist() == [lam, lam]
        assert continuous.to_multiplier(continuous.to_action(lam)) == pytest.approx([lam, lam], rel=1e-6)
    # per-term pairs index each term separately
    if report == "per_term":
        assert discrete.to_action((GRID[0], GRID[8])).tolist() == [0, 8]
        assert discrete.to_multiplier([0, 8]).tolist() == [GRID[0], GRID[8]]


def test_discrete_endpoints_and_off_grid_multipliers():
    c = codec("discrete")
    assert c.to_multiplier(0).tolist() == [0.01, 0.01]
    assert c.to_multiplier(8).tolist() == [100.0, 100.0]
    assert c.to_multiplier(np.int64(4)).tolist() == [1.0, 1.0]
    with pytest.raises(ValueError, match="not on the grid"):
        c.to_action(2.0)


@pytest.mark.parametrize(
    ("action_type", "report", "space"),
    [
        ("continuous", "scalar", "Box"),
        ("continuous", "per_term", "Box"),
        ("discrete", "scalar", "Discrete"),
        ("discrete", "per_term", "MultiDiscrete"),
    ],
)
def test_action_spaces(action_type, report, space):
    c = codec(action_type, report)
    assert type(c.space()).__name__ == space
    rng = np.random.default_rng(0)
    s = c.space()
    s.seed(int(rng.integers(1 << 30)))
    for _ in range(50):  # every sample of the space is a valid action inside the range
        lam = c.to_multiplier(s.sample(), "agent_0")
        assert lam.shape == (2,) and np.all((lam >= 0.01 * (1 - 1e-12)) & (lam <= 100.0 * (1 + 1e-12)))
        if report == "scalar":
            assert lam[0] == lam[1]


def test_codec_errors_name_the_agent():
    with pytest.raises(ValueError, match="action of agent_3: contains NaN"):
        codec().to_multiplier([np.nan], "agent_3")
    with pytest.raises(ValueError, match="action of agent_3: index outside"):
        codec("discrete").to_multiplier(9, "agent_3")
