"""Probe incentive compatibility with PPO: can a learning aircraft gain by misreporting?

One agent learns its report multiplier with stable-baselines3 PPO in ``SingleReport-v1``; the
others report truthfully. Actions are a discrete grid of multipliers, and the environment's
outcome cache makes every revisit of a report profile free (the mechanism is deterministic), so
on a fixed scenario training costs one mechanism run per grid point plus PPO's own updates.
At the end the script prints the policy's distribution over the multipliers next to the exact
utility of each (from the same cached outcomes) and the grid's exact best response.

What to expect: under P1 (no transfers) overstating the weights pays. P4's Clarke pivot removes
most of the gain but not all of it, because its allocation is a local optimum: on
``paper-nominal`` the exact best response of agent 2 on the default grid under P4 is an
understatement, not the truth (``0.3162`` with the package's defaults when this was written, a
gain of 434 or 9e-5 of ``|u|``), so PPO has a small real gain to find there. On ``compact`` with
three agents the truth is agent 0's best response on the grid under P4 and under P6; under P6,
strategyproof by construction, no report beats the truth beyond the QP tolerance anywhere.

    python examples/ppo_probe.py                      # paper-nominal, agent 2 (the paper's agent 3) learns, P4
    python examples/ppo_probe.py --variant P1 --scenario compact --agents 3 --learner 0

Needs the ``rl`` extra: ``pip install -e ".[rl]"``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from rich.console import Console
from rich.table import Table
from stable_baselines3 import PPO

import planners
from aam_vcg_env import SingleReportEnv


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-nominal", help="scenario name or file (default paper-nominal)")
    parser.add_argument("--agents", type=int, default=None, help="agent count for scenario families")
    parser.add_argument("--variant", default="P4", choices=planners.VARIANTS)
    parser.add_argument("--learner", type=int, default=2, help="0-based index of the learning agent (default 2)")
    parser.add_argument("--timesteps", type=int, default=1024, help="PPO environment steps (default 1024)")
    parser.add_argument("--seed", type=int, default=0)
    return parser.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    console = Console()
    torch.set_num_threads(1)
    env = SingleReportEnv(
        learner=args.learner,
        scenario=args.scenario,
        n_agents=args.agents,
        variant=args.variant,
        action_type="discrete",
        reward_mode="scaled",  # u_i / s_i: order one, so PPO's default hyperparameters apply
    )
    model = PPO(
        "MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=10, learning_rate=3e-3, seed=args.seed, device="cpu"
    )
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    elapsed = time.perf_counter() - start

    observation, _ = env.reset(seed=args.seed)
    obs_tensor, _ = model.policy.obs_to_tensor(observation)
    with torch.no_grad():
        probs = model.policy.get_distribution(obs_tensor).distribution.probs.numpy().ravel()
    parallel = env.parallel
    grid = np.array(env.codec.grid)
    table = Table(title=f"{parallel.problem.name} - {args.variant} - agent {args.learner} learns")
    for column in ("multiplier", "policy probability", "utility u_i", "transfer t_i"):
        table.add_column(column, justify="right")
    utilities = []
    for lam, p in zip(grid, probs, strict=True):
        multipliers = np.ones(parallel.n_agents)
        multipliers[args.learner] = lam
        outcome = parallel.evaluate(multipliers)
        utilities.append(outcome.utility[args.learner])
        mark = " (truthful)" if lam == 1.0 else ""
        table.add_row(
            f"{lam:g}{mark}",
            f"{p:.3f}",
            f"{outcome.utility[args.learner]:,.1f}",
            f"{outcome.transfer[args.learner]:,.1f}",
        )
    console.print(table)
    best = grid[int(np.argmax(utilities))]
    console.print(f"learned (greedy) multiplier: {grid[int(np.argmax(probs))]:g}; exact best response: {best:g}")
    cache = parallel.outcomes
    console.print(f"{args.timesteps} steps in {elapsed:.1f} s; mechanism runs {cache.misses}, cache hits {cache.hits}")


if __name__ == "__main__":
    main()
