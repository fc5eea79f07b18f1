"""``aam_vcg_env/Stream-v0``: agents appear when their round comes, report once, are rewarded with
their round's utility, and the episode's stream is the stream mechanism's, bit for bit."""

from __future__ import annotations

import warnings

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import aam_vcg_env
import planners
from aam_vcg_env.infos import NOT_RUN
from aam_vcg_env.stream_env import OBSERVATION_SIZE, STREAM_INFO_SCHEMA, StreamParallelEnv
from planners import scenarios
from planners.streams import RoundRule, run_stream

CONFIG = dict(
    stream="compact-stream", stream_options={"n_aircraft": 5, "seed": 0}, rule={"period": 1.0, "max_agents": 4},
    variant="P3",
)  # fmt: skip
KEYS = [f.key for f in STREAM_INFO_SCHEMA if f.key != "mechanism_seconds"]


def make(**overrides) -> StreamParallelEnv:
    return StreamParallelEnv(**{**CONFIG, **overrides})


def test_parallel_api_test_passes_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(make(), num_cycles=20)


def test_parallel_seed_test():
    parallel_seed_test(make)


def test_agents_appear_report_once_and_get_their_rounds_utility():
    env = make(action_type="discrete")
    observations, infos = env.reset(seed=0)
    seen, changed, steps = [], False, 0
    for agent in env.agents:
        assert infos[agent]["status_code"] == NOT_RUN and list(infos[agent]) == KEYS
        assert observations[agent].shape == (OBSERVATION_SIZE,)
    while env.agents:
        acting = list(env.agents)
        seen += acting
        actions = {a: env.codec.to_action(1.0) for a in acting}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        result = env.rounds[-1]
        for k, agent in enumerate(acting):
            assert terminations[agent] and not truncations[agent]
            assert rewards[agent] == result.outcome.utility[k] == infos[agent]["utility"]
            assert infos[agent]["status_code"] == 0 and infos[agent]["round"] == result.plan.index + 1
            assert list(infos[agent]) == KEYS and not any(np.isnan(float(v)) for v in infos[agent].values())
        for agent in env.agents:  # the next round's aircraft, not acted yet
            assert rewards[agent] == 0.0 and not terminations[agent] and infos[agent]["status_code"] == NOT_RUN
        changed |= bool(env.agents) and set(env.agents) != set(acting)
    assert sorted(seen) == sorted(env.possible_agents) and len(seen) == len(set(seen))  # each reports once
    assert changed and steps >= 3
    stream = env.stream_outcome()
    assert stream.ok and stream.complete and stream.safety.safe


def test_the_episode_is_the_stream_mechanism_bit_for_bit():
    """Aircraft 1 reports x10, the others the truth: the episode's flights are ``run_stream``'s."""
    env = make(action_type="discrete")
    env.reset(seed=0)
    while env.agents:
        env.step({a: env.codec.to_action(10.0 if a == "aircraft_1" else 1.0) for a in env.agents})
    reports = np.ones(5)
    reports[1] = 10.0
    stream = scenarios.get_stream("compact-stream", n_aircraft=5, seed=0)
    direct = run_stream(stream, "P3", reports, rule=RoundRule(period=1.0, max_agents=4))
    for a, b in zip(env.stream_outcome().flights, direct.flights, strict=True):
        assert a.entry == b.entry and np.array_equal(a.states, b.states)
    assert np.array_equal(env.stream_outcome().transfer, direct.transfer)


def test_render_shows_the_stream():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    before = env.render()
    env.step({a: env.action_space(a).sample() for a in env.agents})
    env.step({a: env.action_space(a).sample() for a in env.agents})
    after = env.render()
    assert before.shape == after.shape and before.ndim == 3 and before.shape[2] == 3
    assert not np.array_equal(before, after)
    ansi = make(render_mode="ansi")
    ansi.reset(seed=0)
    assert "round 0" in ansi.render()
    ansi.step({a: ansi.action_space(a).sample() for a in ansi.agents})
    assert "utility" in ansi.render()


def test_registered_and_config_errors_name_the_key():
    assert aam_vcg_env.STREAM_ID in pettingzoo.parallel_registry
    env = pettingzoo.make("parallel", aam_vcg_env.STREAM_ID, **CONFIG)
    assert isinstance(env, StreamParallelEnv) and len(env.possible_agents) == 5
    for key, value in (
        ("variant", "P9"),
        ("reward_mode", "gain"),
        ("rule", {"period": 1.0, "every": 2}),
        ("colour", 1),
    ):
        with pytest.raises(planners.ValidationError) as excinfo:
            make(**{key: value})
        assert excinfo.value.field in (key, "period")
