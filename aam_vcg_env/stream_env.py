"""``aam_vcg_env/Stream-v0``: a PettingZoo ParallelEnv over a stream of arriving aircraft.

Agents appear when their round comes (:mod:`planners.streams.rounds`): ``env.agents`` is the
current round's aircraft (``aircraft_<i>``, ``i`` the arrival index, 0-based). Each reports once,
in the round it joins (its action is a report multiplier, as in ``Landing-v1``), and is rewarded
with its quasilinear utility ``u_i = -J_i(true) - t_i`` when that round allocates it (the round's
Clarke pivots, the committed aircraft held fixed); then it terminates, and the next round's
aircraft appear in the same step's return (reward 0, not terminated). The episode ends with the
stream: ``agents`` is empty and :meth:`StreamParallelEnv.stream_outcome` is the whole stream's
:class:`planners.streams.StreamOutcome` (its rounds, the certified flights).

Observation of aircraft ``i`` (a ``Box`` of 48 floats): its type ``Q_i (16) | Qf_i (16) | R_i (4)``,
its public ``x0_i (4) | goal_i (4) | flight time (1, s)``, then its round's
``time (1, s) | aircraft in the round (1) | committed aircraft (1)``.

Infos: the numeric keys of :data:`STREAM_INFO_SCHEMA` for every agent at reset and at every step
(before its round the numbers are :data:`aam_vcg_env.infos.MISSING` and ``status_code`` is
``NOT_RUN``). A failed round (no allocation, or one that fails its safety check) rewards its
aircraft ``failure_utility * s_i`` (:func:`aam_vcg_env.rewards.utility_scale`) and commits none of them.
"""

from __future__ import annotations

from collections.abc import Mapping
from copy import deepcopy
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

import planners
from aam_vcg_env.actions import ActionCodec, check_step_actions
from aam_vcg_env.config import ACTION_TYPES, RENDER_MODES, REPORTS
from aam_vcg_env.infos import MISSING, NOT_RUN, InfoField, missing_multiplier, number
from aam_vcg_env.rewards import USABLE_BY_PIVOT_FAILURE, utility_scale
from planners import ValidationError, scenarios
from planners.errors import finite_number
from planners.streams import RoundOutcome, RoundPlan, RoundRule, Stream, StreamOutcome
from planners.streams.mechanism import check_reports, finish, run_round
from planners.streams.rounds import StreamState, advance, first_state, next_round

OBSERVATION_SIZE = 48
STREAM_REWARD_MODES = ("utility", "scaled")

#: every key of an aircraft's info dict, in order (``mechanism_seconds`` only with ``include_timings=True``)
STREAM_INFO_SCHEMA: tuple[InfoField, ...] = (
    InfoField(
        "multiplier", "float, or float array (2,) with report='per_term'", "the report `lambda_i` received", "0.0"
    ),
    InfoField("true_cost", "float", "`J_i` of the executed flight under the true type", "0.0"),
    InfoField("reported_cost", "float", "`J_i` of the allocation under the reported type", "0.0"),
    InfoField("pivot_cost", "float", "the Clarke pivot among the round's aircraft (0.0 under P1)", "0.0"),
    InfoField("transfer", "float", "the payment `t_i` (0 under P1)", "0.0"),
    InfoField("utility", "float", "`u_i = -J_i(true) - t_i`", "0.0"),
    InfoField("reward", "float", "the step's reward (`reward_mode`; a failed round's is the failure utility)", "0.0"),
    InfoField("status_code", "int", "the round's status, a key of `planners.STATUS_CODES`", "-1 (`NOT_RUN`)"),
    InfoField("safe", "bool", "the round's executed flights passed its safety check", "False"),
    InfoField(
        "min_separation", "float", "smallest distance to another aircraft of the round or a committed one, m", "0.0"
    ),
    InfoField("central_calls", "int", "central solves of the round", "0"),
    InfoField("round", "int", "the aircraft's round, from 1", "its round"),
    InfoField("round_time", "float", "the round's time (its entry time), s", "its round's"),
    InfoField("round_agents", "int", "aircraft allocated in the round", "its round's"),
    InfoField("committed", "int", "committed aircraft the round keeps clear of", "its round's"),
    InfoField("holds", "int", "rounds the aircraft waited before its own (held)", "its count"),
    InfoField("mechanism_seconds", "float", "wall time of the round, s; only with `include_timings=True`", "0.0"),
)


def default_stream_config() -> dict[str, Any]:
    """The documented defaults of ``Stream-v0`` (a fresh dict each call)."""
    return {
        "stream": "paper-stream",
        "stream_options": {"rate": 0.5, "n_aircraft": 8, "seed": 0},
        "resample": False,
        "variant": "P4",
        "rule": {"period": 4.0, "max_agents": 4},
        "action_type": "continuous",
        "multiplier_range": (0.01, 100.0),
        "multiplier_grid": tuple(float(v) for v in np.logspace(-2, 2, 9)),
        "report": "scalar",
        "reward_mode": "utility",
        "failure_utility": -10.0,
        "mechanism_options": {},
        "include_timings": False,
        "render_mode": None,
    }


def make_stream_config(overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``default_stream_config()`` updated with ``overrides``, every key validated (errors name the key).

    ``stream``: a family name of :data:`planners.scenarios.STREAMS`, a stream file or a
    :class:`planners.streams.Stream`; ``stream_options``: the family's keyword arguments;
    ``resample``: draw the family again at every reset from the episode's generator (its ``seed``);
    ``rule``: :class:`planners.streams.RoundRule` keyword arguments; the other keys as in ``Landing-v1``
    (:func:`aam_vcg_env.default_config`), ``reward_mode`` one of ``utility`` and ``scaled``."""
    config = default_stream_config()
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(config))
    if unknown:
        raise ValidationError(unknown[0], f"unknown config key (known: {', '.join(config)})")
    config.update({k: (v if isinstance(v, Stream) else deepcopy(v)) for k, v in overrides.items()})
    for key, allowed in (
        ("variant", planners.VARIANTS), ("action_type", ACTION_TYPES), ("report", REPORTS),
        ("reward_mode", STREAM_REWARD_MODES),
    ):  # fmt: skip
        if config[key] not in allowed:
            raise ValidationError(key, f"expected one of {allowed}, got {config[key]!r}")
    if config["render_mode"] is not None and config["render_mode"] not in RENDER_MODES:
        raise ValidationError("render_mode", f"expected one of {RENDER_MODES}, got {config['render_mode']!r}")
    if not isinstance(config["stream"], (str, Stream)):
        raise ValidationError(
            "stream", f"expected a name, a file or a planners.streams.Stream, got {config['stream']!r}"
        )
    for key in ("stream_options", "rule", "mechanism_options"):
        if not isinstance(config[key], Mapping):
            raise ValidationError(key, f"expected a mapping, got {config[key]!r}")
    for key in ("resample", "include_timings"):
        if not isinstance(config[key], bool):
            raise ValidationError(key, "must be True or False")
    try:
        RoundRule(**config["rule"])
    except TypeError as exc:
        raise ValidationError("rule", str(exc)) from None
    try:
        planners.MechanismOptions.from_mapping(config["mechanism_options"])
    except ValidationError as exc:
        raise ValidationError(f"mechanism_options.{exc.field}", exc.reason) from None
    config["failure_utility"] = finite_number(config["failure_utility"], "failure_utility")
    return config


class StreamParallelEnv(ParallelEnv):
    """Report multipliers of arriving aircraft, round by round (module docstring).

    Args:
        **config: keys of :func:`default_stream_config` (validated up front).
    """

    metadata = {
        "name": "aam_vcg_stream_v0",
        "render_modes": ["rgb_array", "human", "ansi"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(self, **config: Any) -> None:
        self.config = cfg = make_stream_config(config)
        self.render_mode = cfg["render_mode"]
        self.variant = cfg["variant"]
        self.rule = RoundRule(**cfg["rule"])
        self.options = planners.MechanismOptions.from_mapping(cfg["mechanism_options"])
        self.codec = ActionCodec(cfg["action_type"], cfg["report"], cfg["multiplier_range"], cfg["multiplier_grid"])
        self.cache = planners.MechanismCache()
        self.stream = self._draw(None)
        self.possible_agents = [f"aircraft_{i}" for i in range(self.stream.n_aircraft)]
        self._observation_space = spaces.Box(-np.inf, np.inf, shape=(OBSERVATION_SIZE,), dtype=np.float64)
        self._action_space = self.codec.space()
        self._np_random, _ = seeding.np_random(None)
        self.agents: list[str] = []
        self.rounds: list[RoundOutcome] = []
        self._state: StreamState | None = None
        self._plan: RoundPlan | None = None
        self._reports = np.ones((self.stream.n_aircraft, 2))
        self._holds = np.zeros(self.stream.n_aircraft, dtype=int)

    def _draw(self, rng: np.random.Generator | None) -> Stream:
        cfg = self.config
        if isinstance(cfg["stream"], Stream):
            return cfg["stream"]
        options = dict(cfg["stream_options"])
        if rng is not None and cfg["resample"]:
            options["seed"] = int(rng.integers(2**31 - 1))
        stream = scenarios.get_stream(cfg["stream"], **options)
        if hasattr(self, "possible_agents") and stream.n_aircraft != len(self.possible_agents):
            raise ValidationError("stream_options", "a resampled stream must keep the aircraft count: give n_aircraft")
        return stream

    # -- spaces ------------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    # -- episode -----------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        if self.config["resample"]:
            self.stream = self._draw(self._np_random)
        self.rounds, self._reports = [], np.ones((self.stream.n_aircraft, 2))
        self._holds = np.zeros(self.stream.n_aircraft, dtype=int)
        self._state = first_state(self.stream, self.rule)
        self._next_plan()
        return {a: self.observe(a) for a in self.agents}, {a: self._info(a) for a in self.agents}

    def _next_plan(self) -> None:
        """Advance to the next round that allocates somebody (rounds that only hold are recorded)."""
        while (plan := next_round(self.stream, self.rule, self._state)) is not None and not plan.aircraft:
            self._record(plan, RoundOutcome(plan, None, ()))
        self._plan = plan
        self.agents = [] if plan is None else [self.possible_agents[i] for i in plan.aircraft]

    def _record(self, plan: RoundPlan, outcome: RoundOutcome) -> None:
        for aircraft, _ in plan.held:
            self._holds[aircraft] += 1
        self.rounds.append(outcome)
        self._state = advance(plan, outcome.flights)

    def step(self, actions: dict[str, Any]):
        if self._plan is None:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        check_step_actions(self.agents, actions)
        plan, acted = self._plan, list(self.agents)
        for agent in acted:
            self._reports[self.possible_agents.index(agent)] = self.codec.to_multiplier(actions[agent], agent)
        outcome = run_round(plan, self._reports, self.variant, self.options, self.cache)
        rewards_arr = self._rewards(outcome)
        self._record(plan, outcome)
        observations = {a: self.observe(a, plan) for a in acted}
        infos = {a: self._info(a, plan, outcome, float(rewards_arr[k])) for k, a in enumerate(acted)}
        rewards = {a: float(rewards_arr[k]) for k, a in enumerate(acted)}
        terminations = dict.fromkeys(acted, True)
        self._next_plan()
        for agent in self.agents:  # the next round's aircraft appear
            observations[agent], infos[agent], rewards[agent] = self.observe(agent), self._info(agent), 0.0
            terminations[agent] = False
        truncations = dict.fromkeys(terminations, False)
        return observations, rewards, terminations, truncations, infos

    def _rewards(self, outcome: RoundOutcome) -> np.ndarray:
        scale = utility_scale(outcome.plan.problem)
        result = outcome.outcome
        usable = result.status in USABLE_BY_PIVOT_FAILURE["fallback"] and np.all(np.isfinite(result.utility))
        utility = np.asarray(result.utility, dtype=float) if usable else self.config["failure_utility"] * scale
        return utility / scale if self.config["reward_mode"] == "scaled" else utility

    def stream_outcome(self) -> StreamOutcome:
        """The stream so far (the whole stream once the episode has ended), certified."""
        reports = check_reports(self._reports, self.stream.n_aircraft)
        return finish(self.stream, self.variant, self.rule, self.options, reports, tuple(self.rounds), 0.0)

    # -- observations and infos --------------------------------------------------------------------
    def observe(self, agent: str, plan: RoundPlan | None = None) -> np.ndarray:
        plan = plan if plan is not None else self._plan
        i = self.possible_agents.index(agent)
        a = self.stream.arrivals[i]
        parts = [
            a.Q.ravel(),
            a.Qf.ravel(),
            a.R.ravel(),
            a.x0,
            a.goal,
            [a.flight_steps(self.stream.dynamics.dt) * self.stream.dynamics.dt],
        ]
        parts.append([plan.time(self.stream), len(plan.aircraft), len(plan.committed)])
        return np.concatenate(parts).astype(np.float64)

    def _info(
        self, agent: str, plan: RoundPlan | None = None, outcome: RoundOutcome | None = None, reward: float = 0.0
    ):
        plan = plan if plan is not None else self._plan
        i = self.possible_agents.index(agent)
        info: dict[str, Any] = {"multiplier": missing_multiplier(self.codec.n_terms)}
        info.update(dict.fromkeys(("true_cost", "reported_cost", "pivot_cost", "transfer", "utility"), MISSING))
        info.update(reward=0.0, status_code=NOT_RUN, safe=False, min_separation=MISSING, central_calls=0)
        result = None if outcome is None else outcome.outcome
        if result is not None:
            a = plan.aircraft.index(i)
            lam = result.multipliers[a].astype(np.float64)
            info["multiplier"] = float(lam[0]) if self.codec.n_terms == 1 else lam.copy()
            for key in ("true_cost", "reported_cost", "pivot_cost", "transfer", "utility"):
                info[key] = number(getattr(result, key)[a])
            info.update(reward=number(reward), status_code=planners.status_code(result.status), safe=bool(result.safe))
            info["min_separation"] = number(min(result.min_separation, result.safety.min_moving_separation))
            info["central_calls"] = int(result.central_calls)
        info.update(round=plan.index + 1, round_time=float(plan.time(self.stream)), round_agents=len(plan.aircraft))
        info.update(committed=len(plan.committed), holds=int(self._holds[i]))
        if self.config["include_timings"]:
            info["mechanism_seconds"] = (
                number(result.timings.get("total_s", MISSING)) if result is not None else MISSING
            )
        return info

    # -- rendering ---------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            return None
        if self.render_mode == "rgb_array":
            from aam_vcg_env.rendering.stream import stream_frame

            return stream_frame(self.stream_outcome(), self._render_round())
        text = self._text()
        if self.render_mode == "ansi":
            return text
        print(text)
        return None

    def _render_round(self) -> RoundPlan | None:
        """The round to show: the last one allocated (its new and committed corridors), else the next."""
        allocated = [r for r in self.rounds if r.outcome is not None]
        return allocated[-1].plan if allocated else self._plan

    def _text(self) -> str:
        from aam_vcg_env.rendering.stream import stream_round_table

        return stream_round_table(self.stream, self.rounds[-1] if self.rounds else None, self._plan)

    def close(self) -> None:
        pass


def stream_parallel_env(**config: Any) -> StreamParallelEnv:
    """``aam_vcg_env/Stream-v0`` as a PettingZoo ``ParallelEnv``."""
    return StreamParallelEnv(**config)
