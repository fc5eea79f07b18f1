"""The PettingZoo environment: report multipliers in, quasilinear utility out.

Each agent's action is a report multiplier ``lambda_i`` (it reports ``lambda_i * theta_i``).
``step`` runs the multistage VCG mechanism and the decentralized execution and rewards each
agent with its utility ``u_i = -J_i(true) - t_i`` (or a scaled / truthful-gain version).

Observation of agent ``i`` (a ``Box`` of ``36 + 9 N (+ 2)`` floats, in this order):

    Q_i (16, row-major) | Qf_i (16) | R_i (4) | x0_i (4) | goal_i (4) | landing time of i (1, s)
    | for every other agent j in index order: x0_j (4) | goal_j (4) | landing time of j (1)
    | with rounds > 1: cumulative transfer of i (1) | rounds played / rounds (1)

Only the agent's own type is in its observation; the others' starts, goals and landing times
are public. ``state()`` concatenates every agent's type and public data (and, with several
rounds, all cumulative transfers and the round progress).

Infos: one fixed set of numeric keys at ``reset`` and at every ``step``
(:data:`aam_vcg_env.infos.INFO_SCHEMA`); the run's strings are in :meth:`LandingParallelEnv.run_info`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

import planners
from aam_vcg_env.actions import ActionCodec, check_step_actions
from aam_vcg_env.config import make_config
from aam_vcg_env.generators import ScenarioGenerator, make_generator
from aam_vcg_env.infos import MISSING, NOT_RUN, NOT_RUN_NAME, RunInfo, missing_multiplier, number
from aam_vcg_env.outcome_cache import OutcomeCache
from aam_vcg_env.rendering.text import outcome_summary, outcome_table
from aam_vcg_env.rewards import RewardFunction, make_reward, utility_scale

TYPE_SIZE = 36  # Q (16) + Qf (16) + R (4)
PUBLIC_SIZE = 9  # x0 (4) + goal (4) + landing time (1)
COST_KEYS = ("true_cost", "reported_cost", "pivot_cost", "transfer", "utility")  # per-agent outcome arrays


class LandingParallelEnv(ParallelEnv):
    """Report-multiplier game over the multistage VCG landing mechanism.

    Args:
        **config: keys of :func:`aam_vcg_env.config.default_config` (validated up front).
        generator: optional scenario generator replacing ``config["scenario"]``.
        reward_fn: optional reward function replacing ``config["reward_mode"]``.
    """

    metadata = {
        "name": "aam_vcg_landing_v1",
        "render_modes": ["rgb_array", "human", "ansi"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self, generator: ScenarioGenerator | None = None, reward_fn: RewardFunction | None = None, **config: Any
    ) -> None:
        self.config = make_config(config)
        cfg = self.config
        self.render_mode = cfg["render_mode"]
        self._viewer = None  # aam_vcg_env.rendering.frames.Viewer, created on the first rgb_array render
        self.generator = generator if generator is not None else make_generator(cfg["scenario"], cfg["n_agents"])
        self.reward_fn = (
            reward_fn
            if reward_fn is not None
            else make_reward(cfg["reward_mode"], cfg["failure_utility"], cfg["pivot_failure"])
        )
        self.variant = cfg["variant"]
        self.rounds = cfg["rounds"]
        self.mechanism_options = dict(cfg["mechanism_options"])
        self.codec = ActionCodec(cfg["action_type"], cfg["report"], cfg["multiplier_range"], cfg["multiplier_grid"])
        self.outcomes = OutcomeCache(cfg["outcome_cache_size"])

        self.world = self.generator.make_world()
        n = self.world.n_agents
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._obs_size = TYPE_SIZE + PUBLIC_SIZE * n + (2 if self.rounds > 1 else 0)
        self._observation_space = spaces.Box(-np.inf, np.inf, shape=(self._obs_size,), dtype=np.float64)
        self._action_space = self.codec.space()
        self._np_random, _ = seeding.np_random(None)
        self.problem = self.world
        self.scale = utility_scale(self.world)
        self.round = 0
        self.cumulative_transfer = np.zeros(n)
        self.last_outcome: planners.Outcome | None = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_viewer"] = None  # matplotlib canvases stay in this process; a copy re-creates its own
        return state

    # -- spaces ------------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    @property
    def n_agents(self) -> int:
        return len(self.possible_agents)

    # -- episode -----------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        self.agents = list(self.possible_agents)
        self.round = 0
        self.cumulative_transfer = np.zeros(self.n_agents)
        self.last_outcome = None
        self._start_round()
        infos = {a: self._info(None, i, MISSING) for i, a in enumerate(self.agents)}
        return self._observations(), infos

    def _start_round(self) -> None:
        problem = self.generator.reset_world(self.world, self._np_random)
        if problem.n_agents != self.n_agents:
            raise ValueError(f"scenario generator changed the agent count from {self.n_agents} to {problem.n_agents}")
        self.problem = problem
        self.scale = utility_scale(problem)

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        check_step_actions(self.agents, actions)
        multipliers = np.array([self.codec.to_multiplier(actions[a], a) for a in self.agents])
        outcome = self.evaluate(multipliers)
        rewards_arr = self.reward_fn(outcome, self.scale, lambda i: self._truthful_outcome(multipliers, i))
        usable = outcome.status in (planners.Status.OK, planners.Status.PIVOT_FAILED)
        if usable:
            self.cumulative_transfer += outcome.transfer
        self.last_outcome = outcome
        self.round += 1
        done = self.round >= self.rounds
        rewards = {a: float(rewards_arr[i]) for i, a in enumerate(self.agents)}
        infos = {a: self._info(outcome, i, float(rewards_arr[i])) for i, a in enumerate(self.agents)}
        terminations = {a: done for a in self.agents}
        truncations = {a: False for a in self.agents}
        if not done:
            self._start_round()
        observations = self._observations()
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def evaluate(self, multipliers, problem: planners.Problem | None = None) -> planners.Outcome:
        """The (cached) mechanism outcome for ``multipliers`` in the current (or given) problem."""
        problem = self.problem if problem is None else problem
        return self.outcomes.run(problem, multipliers, self.variant, self.mechanism_options)

    def _truthful_outcome(self, multipliers: np.ndarray, agent: int) -> planners.Outcome:
        truthful = multipliers.copy()
        truthful[agent] = 1.0
        return self.evaluate(truthful)

    # -- observations and infos ----------------------------------------------------------------------
    def _public(self, j: int) -> np.ndarray:
        a = self.problem.agents[j]
        return np.concatenate([a.x0, a.goal, [a.landing_step * self.problem.dynamics.dt]])

    def _type(self, i: int) -> np.ndarray:
        a = self.problem.agents[i]
        return np.concatenate([a.Q.ravel(), a.Qf.ravel(), a.R.ravel()])

    def observe(self, agent: str) -> np.ndarray:
        i = self.possible_agents.index(agent)
        parts = [self._type(i), self._public(i)] + [self._public(j) for j in range(self.n_agents) if j != i]
        if self.rounds > 1:
            parts.append([self.cumulative_transfer[i], self.round / self.rounds])
        return np.concatenate(parts).astype(np.float64)

    def _observations(self) -> dict[str, np.ndarray]:
        return {a: self.observe(a) for a in self.possible_agents}

    def state(self) -> np.ndarray:
        parts = [np.concatenate([self._type(i), self._public(i)]) for i in range(self.n_agents)]
        if self.rounds > 1:
            parts += [self.cumulative_transfer, [self.round / self.rounds]]
        return np.concatenate(parts).astype(np.float64)

    def _info(self, outcome: planners.Outcome | None, i: int, reward: float) -> dict[str, Any]:
        """Agent ``i``'s info: the keys of :data:`aam_vcg_env.infos.INFO_SCHEMA`, all numbers, never NaN
        (``outcome=None`` before the first step)."""
        if outcome is None:
            multiplier = missing_multiplier(self.codec.n_terms)
            costs = dict.fromkeys(COST_KEYS, MISSING)
            code, safe, separation, calls, seconds = NOT_RUN, False, MISSING, 0, MISSING
        else:
            lam = outcome.multipliers[i].astype(np.float64)
            multiplier = float(lam[0]) if self.codec.n_terms == 1 else lam.copy()
            costs = {key: number(getattr(outcome, key)[i]) for key in COST_KEYS}
            code, safe = planners.status_code(outcome.status), bool(outcome.safe)
            separation, calls = number(outcome.min_separation), int(outcome.central_calls)
            seconds = number(outcome.timings.get("total_s", MISSING))
        info = {
            "multiplier": multiplier,
            **costs,
            "reward": number(reward),
            "status_code": code,
            "safe": safe,
            "min_separation": separation,
            "central_calls": calls,
            "round": int(self.round),
            "cumulative_transfer": float(self.cumulative_transfer[i]),
        }
        if self.config["include_timings"]:
            info["mechanism_seconds"] = seconds
        return info

    def run_info(self) -> RunInfo:
        """The last run's scenario name, status name and message (the strings the infos leave out)."""
        outcome = self.last_outcome
        if outcome is None:
            return RunInfo(self.problem.name, self.variant, self.round, NOT_RUN_NAME, NOT_RUN, "")
        status = outcome.status
        return RunInfo(
            outcome.problem.name, outcome.variant, self.round, status.value, planners.status_code(status),
            outcome.message,
        )  # fmt: skip

    # -- rendering ---------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            return None
        if self.render_mode == "rgb_array":
            if self._viewer is None:  # created lazily: matplotlib is only imported when frames are asked for
                from aam_vcg_env.rendering.frames import Viewer

                self._viewer = Viewer()
            return self._viewer.frame(self.problem, self.last_outcome)
        text = self._text()
        if self.render_mode == "ansi":
            return text
        print(text)
        return None

    def _text(self) -> str:
        if self.last_outcome is None:
            return f"{self.problem.name}: {self.n_agents} agents, round {self.round}/{self.rounds}, no allocation yet"
        return outcome_table(self.last_outcome) + "\n" + outcome_summary(self.last_outcome)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


def raw_env(**config: Any) -> LandingParallelEnv:
    """The unwrapped parallel environment."""
    return LandingParallelEnv(**config)


def parallel_env(**config: Any) -> LandingParallelEnv:
    """``aam_vcg_env/Landing-v1`` as a PettingZoo ``ParallelEnv``."""
    return LandingParallelEnv(**config)


def env(**config: Any):
    """The AEC version (``pettingzoo.utils.parallel_to_aec``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**config))
