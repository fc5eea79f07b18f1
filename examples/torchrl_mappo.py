"""Multi-agent PPO (MAPPO, or IPPO) on the report game, built the way TorchRL's multi-agent PPO tutorial builds it.

The ParallelEnv goes into TorchRL as it is (``PettingZooWrapper``; one group, ``"agent"``, of all the
aircraft). The policy is a ``MultiAgentMLP`` with parameter sharing whose outputs feed a ``TanhNormal``
over the continuous action (``log10 lambda`` in ``[-2, 2]``); the critic is a ``MultiAgentMLP`` too,
centralised (it sees every agent's observation: MAPPO, the default) or decentralised (``--ippo``).
A ``Collector`` (TorchRL's synchronous collector, formerly ``SyncDataCollector``) gathers
``--frames-per-batch`` mechanism runs, GAE computes the advantages, and ``ClipPPOLoss`` is minimised
over ``--epochs`` passes of minibatches drawn without replacement, with the tutorial's learning rate
(3e-4). Rewards are ``u_i / s_i`` (``reward_mode="scaled"``), as in ``examples/marl_ppo.py``.

One change to the tutorial's recipe, for a one-shot game: the advantage is centred per agent (its
batch mean subtracted), not left as it is and not standardised. Every observation is the same at
every step, so the critic can only learn each agent's mean reward; until it has, the raw advantage
carries its error as one sign for every sample, which drove the ``TanhNormal`` to a bound (under P1
as under P6, at lr 3e-3), while dividing by the spread blows P6's flat utility (differences of about 1e-6 of
``|u_i|``, the QP tolerance) up into a signal the policy follows away from the truth.

At the end the script prints each agent's learned (deterministic) multiplier and the NashConv of the
learned profile beside the truthful one (:func:`aam_vcg_env.studies.exploitability.nash_conv`: each
agent's best-response gain with the others fixed, and their sum).

    python examples/torchrl_mappo.py --variant P1                   # compact-3, 3,000 agent steps, seed 0
    python examples/torchrl_mappo.py --variant P6 --ippo --out results/ippo-P6
    tensorboard --logdir results/torchrl-mappo/tensorboard

Writes ``--out`` (default ``results/torchrl-mappo``): ``profile.json`` (the learned multipliers, their
NashConv; ``aam-vcg probe --profile profile.json`` reads it), ``policy.pt`` (the policy's weights),
``curve.csv`` (per iteration: each agent's mean reward and mean ``log10 lambda``) and the TensorBoard
logs in ``tensorboard/``. Needs the ``rl`` extra: ``pip install -e ".[rl]"``.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from tensordict.nn import TensorDictModule, set_composite_lp_aggregate
from tensordict.nn.distributions import NormalParamExtractor
from torchrl.collectors import Collector
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.data.replay_buffers.storages import LazyTensorStorage
from torchrl.envs import Compose, DoubleToFloat, RewardSum, TransformedEnv
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators
from torchrl.record.loggers.tensorboard import TensorboardLogger

import aam_vcg_env
import planners
from aam_vcg_env.cli.mechanism_flags import add_mechanism_flags, mechanism_options
from aam_vcg_env.studies.exploitability import nash_conv

GROUP = "agent"  # PettingZooWrapper's group of agent_0 .. agent_{N-1}
# TorchRL names the PettingZoo version it was tested with; any other version gets this note
warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested using version")


@dataclass(frozen=True)
class Settings:
    """What one training run does (every field validated; an error names it)."""

    scenario: str = "compact"
    agents: int = 3
    variant: str = "P1"
    steps: int = 3000  # agent steps in all (rounded up to whole batches): steps / agents mechanism runs
    frames_per_batch: int = 40  # mechanism runs collected per iteration
    epochs: int = 10  # passes over each batch
    minibatch: int = 20  # mechanism runs per minibatch
    lr: float = 3e-4  # the tutorial's
    clip_epsilon: float = 0.2
    entropy_coeff: float = 1e-4
    max_grad_norm: float = 1.0
    initial_scale: float = 0.37  # the policy's initial spread in action units (e^-1, as in marl_ppo.py)
    hidden: int = 64  # cells per hidden layer (two layers) of the policy and the critic
    mappo: bool = True  # centralised critic (MAPPO); False: decentralised (IPPO)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("agents", "steps", "frames_per_batch", "epochs", "minibatch", "hidden"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise planners.ValidationError(name, f"must be an integer >= 1, got {value!r}")
        for name in ("lr", "clip_epsilon", "max_grad_norm", "initial_scale"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise planners.ValidationError(name, f"must be a positive finite number, got {value!r}")
        if not (isinstance(self.entropy_coeff, (int, float)) and np.isfinite(self.entropy_coeff)):
            raise planners.ValidationError("entropy_coeff", f"must be a finite number, got {self.entropy_coeff!r}")
        if self.variant not in planners.VARIANTS:
            raise planners.ValidationError("variant", f"expected one of {planners.VARIANTS}, got {self.variant!r}")
        if self.minibatch > self.frames_per_batch:
            raise planners.ValidationError("minibatch", f"{self.minibatch} > frames_per_batch {self.frames_per_batch}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise planners.ValidationError("seed", f"must be an integer, got {self.seed!r}")

    @property
    def iterations(self) -> int:
        """Collect-and-train iterations: whole batches covering ``steps`` agent steps."""
        return -(-self.steps // (self.agents * self.frames_per_batch))

    @property
    def agent_steps(self) -> int:
        """The agent steps actually trained (``steps`` rounded up to whole batches)."""
        return self.iterations * self.frames_per_batch * self.agents


def env_config(settings: Settings, options: dict[str, Any]) -> dict[str, Any]:
    config = {"scenario": settings.scenario, "n_agents": settings.agents, "variant": settings.variant}
    config["reward_mode"] = "scaled"
    if options:
        config["mechanism_options"] = options
    return config


def make_env(parallel: aam_vcg_env.LandingParallelEnv) -> TransformedEnv:
    """The ParallelEnv wrapped as TorchRL wraps any PettingZoo env, with float32 observations and a reward sum."""
    base = PettingZooWrapper(env=parallel, device="cpu")
    return TransformedEnv(
        base,
        Compose(
            DoubleToFloat(in_keys=[(GROUP, "observation")]),
            RewardSum(in_keys=[base.reward_key], out_keys=[(GROUP, "episode_reward")]),
        ),
    )


def make_policy(env: TransformedEnv, settings: Settings) -> ProbabilisticActor:
    """A shared-parameter ``MultiAgentMLP`` giving each agent a loc and a scale, then a ``TanhNormal`` on [-1, 1]."""
    net = torch.nn.Sequential(
        MultiAgentMLP(
            n_agent_inputs=env.observation_spec[GROUP, "observation"].shape[-1],
            n_agent_outputs=2 * env.full_action_spec[env.action_key].shape[-1],
            n_agents=settings.agents,
            centralised=False,  # each agent acts on its own observation
            share_params=True,
            depth=2,
            num_cells=settings.hidden,
            activation_class=torch.nn.Tanh,
        ),
        NormalParamExtractor(scale_mapping=f"biased_softplus_{settings.initial_scale}"),
    )
    module = TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")])
    space = env.full_action_spec_unbatched[env.action_key].space
    return ProbabilisticActor(
        module=module,
        spec=env.full_action_spec_unbatched,
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[env.action_key],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": space.low, "high": space.high},
        return_log_prob=True,
    )


def make_critic(env: TransformedEnv, settings: Settings) -> TensorDictModule:
    """One value per agent: from every agent's observation (MAPPO) or from its own (IPPO)."""
    net = MultiAgentMLP(
        n_agent_inputs=env.observation_spec[GROUP, "observation"].shape[-1],
        n_agent_outputs=1,
        n_agents=settings.agents,
        centralised=settings.mappo,
        share_params=True,
        depth=2,
        num_cells=settings.hidden,
        activation_class=torch.nn.Tanh,
    )
    return TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "state_value")])


def learned_multipliers(env: TransformedEnv, policy: ProbabilisticActor, codec, seed: int) -> np.ndarray:
    """Each agent's deterministic report (the policy's mode) on the observations of ``reset(seed)``."""
    env.set_seed(seed)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        actions = policy(env.reset())[env.action_key].numpy()
    return np.array([codec.to_multiplier(a.astype(np.float32), f"agent_{i}")[0] for i, a in enumerate(actions)])


@dataclass(frozen=True)
class Training:
    """The trained policy, its learning curve and every agent's deterministic report before and after training."""

    policy: ProbabilisticActor
    curve: pd.DataFrame
    initial: np.ndarray
    learned: np.ndarray


def train(settings: Settings, config: dict[str, Any], log_dir: Path) -> Training:
    """MAPPO (or IPPO) for ``settings.steps`` agent steps, logging to TensorBoard in ``log_dir``."""
    torch.manual_seed(settings.seed)
    parallel = aam_vcg_env.parallel_env(**config)
    env = make_env(parallel)
    policy, critic = make_policy(env, settings), make_critic(env, settings)
    initial = learned_multipliers(env, policy, parallel.codec, settings.seed)
    env.set_seed(settings.seed)
    frames = settings.iterations * settings.frames_per_batch
    collector = Collector(
        env, policy, frames_per_batch=settings.frames_per_batch, total_frames=frames, device="cpu",
        auto_register_policy_transforms=True,
    )  # fmt: skip
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(settings.frames_per_batch),
        sampler=SamplerWithoutReplacement(),
        batch_size=settings.minibatch,
    )
    loss_module = ClipPPOLoss(
        actor_network=policy,
        critic_network=critic,
        clip_epsilon=settings.clip_epsilon,
        entropy_coeff=settings.entropy_coeff,
        normalize_advantage=False,  # centred per agent below instead (dividing by the spread blows up P6's ties)
    )
    loss_module.set_keys(
        reward=env.reward_key,
        action=env.action_key,
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss_module.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.9)
    optim = torch.optim.Adam(loss_module.parameters(), settings.lr)
    logger = TensorboardLogger(
        exp_name=f"{settings.variant}-{'mappo' if settings.mappo else 'ippo'}", log_dir=str(log_dir)
    )
    rows = []
    for iteration, data in enumerate(collector):
        with torch.no_grad():
            loss_module.value_estimator(
                data, params=loss_module.critic_network_params, target_params=loss_module.target_critic_network_params
            )
            advantage = data.get(loss_module.tensor_keys.advantage)  # (frames, agents, 1)
            data.set(loss_module.tensor_keys.advantage, advantage - advantage.mean(0, keepdim=True))
        buffer.extend(data.reshape(-1))
        for _ in range(settings.epochs):
            for _ in range(settings.frames_per_batch // settings.minibatch):
                losses = loss_module(buffer.sample())
                loss = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
                loss.backward()
                torch.nn.utils.clip_grad_norm_(loss_module.parameters(), settings.max_grad_norm)
                optim.step()
                optim.zero_grad()
        collector.update_policy_weights_()
        reward = data["next", GROUP, "reward"].squeeze(-1).mean(0).numpy()
        lam = np.log10(data["next", GROUP, "info", "multiplier"].numpy()).mean(0)
        step = (iteration + 1) * settings.frames_per_batch * settings.agents
        row = {"iteration": iteration + 1, "agent_steps": step}
        for i in range(settings.agents):
            row[f"reward_{i}"], row[f"log10_multiplier_{i}"] = float(reward[i]), float(lam[i])
            logger.log_scalar(f"report/agent_{i}_reward", float(reward[i]), step=step)
            logger.log_scalar(f"report/agent_{i}_log10_multiplier", float(lam[i]), step=step)
        for key in ("loss_objective", "loss_critic", "loss_entropy"):
            logger.log_scalar(f"train/{key}", losses[key].item(), step=step)
        rows.append(row)
    collector.shutdown()
    return Training(
        policy, pd.DataFrame(rows), initial, learned_multipliers(env, policy, parallel.codec, settings.seed)
    )


def parse_args(argv=None) -> tuple[Settings, argparse.Namespace]:
    defaults = Settings()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=defaults.scenario, help="scenario name or file (default compact)")
    parser.add_argument("--agents", type=int, default=defaults.agents, help="agent count (default 3)")
    parser.add_argument("--variant", default=defaults.variant, choices=planners.VARIANTS)
    parser.add_argument("--steps", type=int, default=defaults.steps, help="agent steps in all (default 3000)")
    parser.add_argument("--frames-per-batch", type=int, default=defaults.frames_per_batch, help="runs per iteration")
    parser.add_argument("--epochs", type=int, default=defaults.epochs, help="passes over each batch (default 10)")
    parser.add_argument("--minibatch", type=int, default=defaults.minibatch, help="runs per minibatch (default 20)")
    parser.add_argument("--lr", type=float, default=defaults.lr, help="Adam learning rate (default 3e-4)")
    parser.add_argument("--ippo", action="store_true", help="decentralised critic (IPPO); default MAPPO")
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--out", default="results/torchrl-mappo", help="profile, policy, curve, TensorBoard logs")
    parser.add_argument("--no-nashconv", action="store_true", help="skip the exploitability search at the end")
    parser.add_argument("--grid-size", type=int, default=9, help="best-response grid points (default 9)")
    parser.add_argument("--refine-evals", type=int, default=12, help="best-response Brent evaluations (default 12)")
    add_mechanism_flags(parser.add_argument_group("mechanism options (e.g. --sampled-safety)"))
    args = parser.parse_args(argv)
    try:
        settings = Settings(
            scenario=args.scenario, agents=args.agents, variant=args.variant, steps=args.steps,
            frames_per_batch=args.frames_per_batch, epochs=args.epochs, minibatch=args.minibatch, lr=args.lr,
            mappo=not args.ippo, seed=args.seed,
        )  # fmt: skip
    except planners.ValidationError as exc:
        parser.error(f"--{exc.field.replace('_', '-')}: {exc.reason}")
    return settings, args


def main(argv=None) -> None:
    settings, args = parse_args(argv)
    torch.set_num_threads(1)
    set_composite_lp_aggregate(False).set()  # one log-prob per agent, as the tutorial keeps them
    config = env_config(settings, mechanism_options(args))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    training = train(settings, config, out / "tensorboard")
    elapsed = time.perf_counter() - start
    learned = training.learned
    torch.save(training.policy.state_dict(), out / "policy.pt")
    training.curve.to_csv(out / "curve.csv", index=False)

    env = aam_vcg_env.parallel_env(**config)
    env.reset(seed=settings.seed)
    mode = "MAPPO" if settings.mappo else "IPPO"
    print(f"{env.problem.name} - {settings.variant} - {mode}, {settings.steps} agent steps, seed {settings.seed}")
    summary: dict[str, Any] = {
        "scenario": env.problem.name, "variant": settings.variant, "mode": mode.lower(), "steps": settings.steps,
        "agent_steps": settings.agent_steps, "seed": settings.seed, "multipliers": learned.tolist(),
        "initial_multipliers": training.initial.tolist(), "seconds": round(elapsed, 1), "settings": asdict(settings),
        "mechanism_options": config.get("mechanism_options", {}),
    }  # fmt: skip
    results = {}
    if not args.no_nashconv:
        search = {"grid_size": args.grid_size, "max_refine_evals": args.refine_evals}
        results = {"learned": nash_conv(env, learned, **search), "truthful": nash_conv(env, **search)}
    for i in range(env.n_agents):
        gains = "  ".join(f"gain ({name}) {r.gains[i]:,.4g}" for name, r in results.items())
        print(f"agent {i}: learned lambda {learned[i]:.4g} (log10 {np.log10(learned[i]):+.3f}; initial "
              f"{training.initial[i]:.4g})  {gains}")  # fmt: skip
    for name, r in results.items():
        summary[f"nash_conv_{name}"] = r.nash_conv
        summary[f"nash_conv_rel_{name}"] = r.nash_conv_rel
        summary[f"gains_{name}"] = r.gains.tolist()
        print(f"NashConv of the {name} profile: {r.nash_conv:,.4g} ({r.nash_conv_rel:.3g} of sum |u_i|)")
    (out / "profile.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"{settings.steps} agent steps in {elapsed:.1f} s; profile.json, policy.pt, curve.csv, tensorboard/ in {out}")


if __name__ == "__main__":
    main()
