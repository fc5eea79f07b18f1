"""``aam_vcg_env/SingleReport-v1``: one learning agent reports, the others follow fixed policies.

A Gymnasium ``Env`` over :class:`aam_vcg_env.env.LandingParallelEnv`: the learner's
observation and action spaces are those of its agent in the parallel env; every other agent
acts through a report policy (anything with ``act(observation) -> action``; truthful when
not given). The learner is a fixed index, or drawn per episode with ``learner="random"``.
Its info is the learner's info of the parallel env (:data:`aam_vcg_env.infos.INFO_SCHEMA`) plus
``learner``, at reset and at every step; :meth:`SingleReportEnv.run_info` has the run's strings.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from aam_vcg_env.env import LandingParallelEnv
from aam_vcg_env.infos import RunInfo
from aam_vcg_env.policy import ReportPolicy
from planners import ValidationError


class SingleReportEnv(gym.Env):
    """Single-agent view of the report game.

    Args:
        learner: index of the learning agent, or ``"random"`` (drawn at each reset from the
            episode RNG).
        opponents: policies of the other agents: one policy for all, or a mapping from agent
            index to policy; agents without one report truthfully.
        **config: environment config (:func:`aam_vcg_env.config.default_config`).
    """

    metadata = {"render_modes": ["rgb_array", "human", "ansi"], "render_fps": 10}

    def __init__(
        self,
        learner: int | str = 0,
        opponents: ReportPolicy | Mapping[int, ReportPolicy] | None = None,
        **config: Any,
    ) -> None:
        self.parallel = LandingParallelEnv(**config)
        n = self.parallel.n_agents
        if learner != "random" and (isinstance(learner, bool) or not isinstance(learner, (int, np.integer))):
            raise ValidationError("learner", f"expected an agent index or 'random', got {learner!r}")
        if learner != "random" and not 0 <= learner < n:
            raise ValidationError("learner", f"index {learner} outside [0, {n - 1}]")
        self.learner_mode = learner
        self.learner = 0 if learner == "random" else int(learner)
        if opponents is None or isinstance(opponents, Mapping):
            self.opponents = dict(opponents or {})
        else:
            self.opponents = {j: opponents for j in range(n)}
        self.render_mode = self.parallel.render_mode
        self.observation_space = self.parallel.observation_space("agent_0")
        self.action_space = self.parallel.action_space("agent_0")
        without_policy = [j for j in range(n) if j not in self.opponents]
        if learner != "random":
            without_policy = [j for j in without_policy if j != self.learner]
        self._truthful_action = None  # the action of lambda = 1, for opponents without a policy
        if without_policy:
            try:
                self._truthful_action = self.parallel.codec.to_action(1.0)
            except ValueError:
                raise ValidationError(
                    "opponents",
                    f"agents {without_policy} have no policy and report truthfully (lambda = 1), but 1 is not on "
                    "the grid (multiplier_grid): give them policies or put 1 on the grid",
                ) from None
        self._observations: dict[str, np.ndarray] = {}

    @property
    def codec(self):
        return self.parallel.codec

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        observations, infos = self.parallel.reset(seed=seed, options=options)
        if self.learner_mode == "random":
            self.learner = int(self.np_random.integers(self.parallel.n_agents))
        self._observations = observations
        name = self.parallel.possible_agents[self.learner]
        info = dict(infos[name], learner=self.learner)
        return observations[name], info

    def _opponent_action(self, j: int) -> Any:
        policy = self.opponents.get(j)
        if policy is None:
            return self._truthful_action
        return policy.act(self._observations[self.parallel.possible_agents[j]])

    def step(self, action):
        names = self.parallel.possible_agents
        actions = {name: self._opponent_action(j) for j, name in enumerate(names) if j != self.learner}
        actions[names[self.learner]] = action
        observations, rewards, terminations, truncations, infos = self.parallel.step(actions)
        self._observations = observations
        me = names[self.learner]
        info = dict(infos[me], learner=self.learner)
        return observations[me], rewards[me], terminations[me], truncations[me], info

    def run_info(self) -> RunInfo:
        """The last run's scenario name, status name and message (:meth:`LandingParallelEnv.run_info`)."""
        return self.parallel.run_info()

    def render(self):
        return self.parallel.render()
