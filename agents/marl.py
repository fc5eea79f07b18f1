"""Every agent learns at once: the ParallelEnv through SuperSuit into stable-baselines3 PPO.

The recipe PettingZoo documents for SB3: ``supersuit.pettingzoo_env_to_vec_env_v1`` turns the
``N`` agents of one :class:`aam_vcg_env.LandingParallelEnv` into ``N`` slots of a vector env,
``supersuit.concat_vec_envs_v1`` stacks ``copies`` of it (in ``workers`` processes when
``workers > 0``, SuperSuit's multiprocessing), and one PPO policy is shared by every slot. The
policy tells the agents apart by their observation, which starts with the agent's own type
(``Q``, ``Qf``, ``R``) and its own start, goal and landing time (docs/environment.md).

Independent learners (``independent=True``): one PPO per agent, each training on its agent's
slots of the same vector env through :class:`AgentSlots`; the learners run ``PPO.learn`` in
threads and every env step waits until all of them have chosen their actions (a barrier), so
they learn simultaneously on the same joint rollouts.

SuperSuit merges the infos of the reset that follows a finished episode over that episode's last
step infos (``{**step, **reset}``); the env's infos have the same keys at reset and at a step
(:data:`aam_vcg_env.INFO_SCHEMA`), so :class:`ResetInfosAside` moves the reset's under one key,
``"reset_info"``, and SB3 sees the last step's numbers.

:class:`MultiplierLog` records, per env step, every agent's reward and ``log10 lambda`` (the
learning curve) and writes their means to SB3's logger (TensorBoard with ``tensorboard_log``).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import supersuit as ss
from pettingzoo.utils.wrappers import BaseParallelWrapper
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

import aam_vcg_env

#: PPO settings for the one-shot report game: short rollouts, rewards u_i / s_i of order one, and an
#: initial exploration of about 0.8 decades of lambda (std e^-1 in action units of 2 decades)
PPO_DEFAULTS: dict[str, Any] = {
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 10,
    "learning_rate": 3e-3,
    "policy_kwargs": {"log_std_init": -1.0},
}


class SeededMonitor(VecMonitor):
    """SB3's ``VecMonitor`` (episode statistics for the logger) whose ``seed()`` reaches SuperSuit's
    concatenated env (its SB3 wrapper has no ``seed()``, which PPO calls): the seed applies at the
    next reset, copy ``c`` getting ``seed + c``, and later resets go on from there."""

    _pending_seed: int | None = None

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":  # SuperSuit's env has the attribute but no get_attr() for it
            return [self.venv.render_mode] * self.num_envs
        return super().get_attr(attr_name, indices)

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._pending_seed = seed
        return [None if seed is None else seed + k for k in range(self.num_envs)]

    def reset(self):
        if self._pending_seed is not None:
            self.venv.venv.reset(seed=self._pending_seed)
            self._pending_seed = None
        return super().reset()


class ResetInfosAside(BaseParallelWrapper):
    """The parallel env with each agent's reset info under ``"reset_info"``, so that SuperSuit's merge of
    the next episode's reset infos over a finished episode's step infos keeps the step's values on top."""

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        return observations, {agent: {"reset_info": info} for agent, info in infos.items()}


def make_vec_env(copies: int = 1, workers: int = 0, seed: int = 0, **config: Any) -> SeededMonitor:
    """The SB3 vector env of ``copies`` x ``N`` agent slots (slot ``c N + i`` is agent ``i`` of copy ``c``)."""
    config.setdefault("reward_mode", "scaled")
    parallel = aam_vcg_env.parallel_env(**config)
    venv = ss.pettingzoo_env_to_vec_env_v1(ResetInfosAside(parallel))
    venv = ss.concat_vec_envs_v1(venv, copies, num_cpus=workers, base_class="stable_baselines3")
    venv = SeededMonitor(venv)
    venv.seed(seed)
    venv.n_agents = parallel.n_agents  # type: ignore[attr-defined]
    venv.codec = parallel.codec  # type: ignore[attr-defined]
    return venv


@dataclass
class Curve:
    """Per env step: the total agent steps so far, every agent's mean reward and mean log10 lambda."""

    steps: list[int] = field(default_factory=list)
    reward: list[np.ndarray] = field(default_factory=list)
    log_multiplier: list[np.ndarray] = field(default_factory=list)


class MultiplierLog(BaseCallback):
    """Records each agent's reward and ``log10 lambda`` from the step infos (agent ``slot % n_agents``)."""

    def __init__(self, n_agents: int, curve: Curve | None = None, agent: int | None = None) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.agent = agent  # independent learners: the one agent whose slots this model sees
        self.curve = curve if curve is not None else Curve()

    def _on_step(self) -> bool:
        infos, rewards = self.locals["infos"], np.asarray(self.locals["rewards"], dtype=float)
        n = self.n_agents if self.agent is None else 1
        lam = np.array([float(np.ravel(info["multiplier"])[0]) for info in infos]).reshape(-1, n)
        reward = rewards.reshape(-1, n)
        self.curve.steps.append(int(self.num_timesteps) * (1 if self.agent is None else self.n_agents))
        self.curve.reward.append(reward.mean(axis=0))
        self.curve.log_multiplier.append(np.log10(lam).mean(axis=0))
        for j in range(n):
            name = f"agent_{j if self.agent is None else self.agent}"
            self.logger.record_mean(f"report/{name}_log10_multiplier", float(np.log10(lam[:, j]).mean()))
            self.logger.record_mean(f"report/{name}_reward", float(reward[:, j].mean()))
        return True


class _Hub:
    """Steps the shared vector env once every agent's learner has submitted its slots' actions."""

    def __init__(self, venv: VecEnv, n_agents: int, timeout: float = 600.0) -> None:
        self.venv, self.n_agents = venv, n_agents
        self.actions = np.zeros((venv.num_envs, *venv.action_space.shape), dtype=venv.action_space.dtype)
        self.barrier = threading.Barrier(n_agents, action=self._advance, timeout=timeout)
        self.mode = "reset"
        self.result: tuple = ()

    def slots(self, i: int) -> np.ndarray:
        return np.arange(i, self.venv.num_envs, self.n_agents)

    def _advance(self) -> None:
        if self.mode == "reset":
            self.result = (self.venv.reset(),)
        else:
            self.result = self.venv.step(self.actions)

    def wait(self, mode: str) -> tuple:
        self.mode = mode
        try:
            self.barrier.wait()
        except threading.BrokenBarrierError:
            raise RuntimeError("another learner failed; see its error") from None
        return self.result


class AgentSlots(VecEnv):
    """Agent ``i``'s slots of a shared vector env, as an SB3 ``VecEnv`` of its own (independent learners)."""

    def __init__(self, hub: _Hub, i: int) -> None:
        self.hub, self.i, self.idx = hub, i, hub.slots(i)
        super().__init__(len(self.idx), hub.venv.observation_space, hub.venv.action_space)

    def reset(self):
        return self.hub.wait("reset")[0][self.idx]

    def step_async(self, actions) -> None:
        self.hub.actions[self.idx] = np.asarray(actions).reshape(self.hub.actions[self.idx].shape)

    def step_wait(self):
        obs, rewards, dones, infos = self.hub.wait("step")
        return obs[self.idx], rewards[self.idx], dones[self.idx], [infos[k] for k in self.idx]

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name, None)] * self.num_envs

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        raise NotImplementedError("AgentSlots forwards no env methods")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * self.num_envs


@dataclass
class Training:
    """The trained model(s) (one, or one per agent), the learning curve and the vector env."""

    models: list[PPO]
    curve: Curve
    venv: VecEnv
    n_agents: int

    @property
    def independent(self) -> bool:
        return len(self.models) > 1

    def model_of(self, i: int) -> PPO:
        return self.models[i if self.independent else 0]


def train(
    steps: int,
    independent: bool = False,
    seed: int = 0,
    copies: int = 1,
    workers: int = 0,
    tensorboard: str | None = None,
    progress_bar: bool = False,
    ppo: dict[str, Any] | None = None,
    **config: Any,
) -> Training:
    """PPO on every agent at once for ``steps`` agent steps (``steps / N`` mechanism runs per copy)."""
    venv = make_vec_env(copies, workers, seed, **config)
    n = venv.n_agents
    kwargs = {**PPO_DEFAULTS, **(ppo or {})}
    curve = Curve()
    if not independent:
        model = PPO("MlpPolicy", venv, seed=seed, device="cpu", tensorboard_log=tensorboard, **kwargs)
        model.learn(steps, callback=MultiplierLog(n, curve), progress_bar=progress_bar, tb_log_name="shared")
        return Training([model], curve, venv, n)
    hub = _Hub(venv, n)
    models = [
        PPO("MlpPolicy", AgentSlots(hub, i), seed=seed + i, device="cpu", tensorboard_log=tensorboard, **kwargs)
        for i in range(n)
    ]
    curves = [Curve() for _ in range(n)]
    errors: list[BaseException] = []

    def learn(i: int) -> None:
        try:
            models[i].learn(
                steps // n, callback=MultiplierLog(n, curves[i], agent=i), progress_bar=progress_bar and i == 0,
                tb_log_name=f"agent_{i}",
            )  # fmt: skip
        except BaseException as exc:  # noqa: BLE001 - re-raised below, after the others stop
            errors.append(exc)
            hub.barrier.abort()

    threads = [threading.Thread(target=learn, args=(i,), name=f"learner-{i}") for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    curve.steps = curves[0].steps
    curve.reward = [np.concatenate(r) for r in zip(*(c.reward for c in curves), strict=True)]
    curve.log_multiplier = [np.concatenate(r) for r in zip(*(c.log_multiplier for c in curves), strict=True)]
    return Training(models, curve, venv, n)


def learned_multipliers(training: Training, observations: Sequence[np.ndarray], codec) -> np.ndarray:
    """Each agent's deterministic report ``lambda_i`` for its observation (``observations[i]``)."""
    lam = []
    for i, obs in enumerate(observations):
        action, _ = training.model_of(i).predict(obs, deterministic=True)
        action = np.asarray(action)
        lam.append(codec.to_multiplier(int(action) if action.ndim == 0 else action, f"agent_{i}")[0])
    return np.array(lam, dtype=float)
