"""Every agent learns at once: PPO on the ParallelEnv through SuperSuit, then the NashConv of what it learned.

All agents of ``aam_vcg_env/Landing-v1`` learn their report multipliers simultaneously
(:mod:`agents.marl`: SuperSuit's ``pettingzoo_env_to_vec_env_v1`` and ``concat_vec_envs_v1``,
one stable-baselines3 PPO policy shared by all agents and conditioned on the observation, which
starts with the agent's own type; ``--independent`` for one policy per agent). Continuous actions
(``log10 lambda`` in ``[-2, 2]``), rewards ``u_i / s_i``. At the end the script prints each
agent's learned (deterministic) multiplier and the exploitability of the learned profile beside
the truthful one: each agent's best-response gain with the others fixed, and their sum, NashConv
(:func:`aam_vcg_env.studies.exploitability.nash_conv`).

    python examples/marl_ppo.py --variant P1 --scenario compact --agents 3 --steps 960
    python examples/marl_ppo.py --variant P6 --scenario compact --agents 3 --steps 3000 --out results/marl-P6
    python examples/marl_ppo.py --variant P4 --independent --tensorboard runs/    # tensorboard --logdir runs/

Writes ``--out`` (default ``results/marl``): ``model.zip`` (or ``agent_<i>.zip`` with
``--independent``; ``aam-vcg probe --profile`` reads either), ``profile.json`` (the learned
multipliers), ``curve.csv`` and ``learning_curve.png``. Needs the ``rl`` extra: ``pip install -e ".[rl]"``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from rich.console import Console
from rich.table import Table

import aam_vcg_env
import planners
from aam_vcg_env.cli.mechanism_flags import add_mechanism_flags, mechanism_options
from aam_vcg_env.studies.exploitability import nash_conv
from agents.marl import Curve, train


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="compact", help="scenario name or file (default compact)")
    parser.add_argument("--agents", type=int, default=3, help="agent count for scenario families (default 3)")
    parser.add_argument("--variant", default="P1", choices=planners.VARIANTS)
    parser.add_argument("--steps", type=int, default=960, help="agent steps in all (steps / N mechanism runs per copy)")
    parser.add_argument("--independent", action="store_true", help="one PPO policy per agent (default: one shared)")
    parser.add_argument("--copies", type=int, default=1, help="copies of the env stepped together (default 1)")
    parser.add_argument("--workers", type=int, default=0, help="processes stepping the copies (0: this process)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tensorboard", default=None, metavar="DIR", help="write TensorBoard logs to DIR")
    parser.add_argument("--out", default="results/marl", help="model, profile, curve (default results/marl)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-nashconv", action="store_true", help="skip the exploitability search at the end")
    add_mechanism_flags(parser.add_argument_group("mechanism options (e.g. --sampled-safety)"))
    return parser.parse_args(argv)


def curve_frame(curve: Curve, window: int = 20) -> pd.DataFrame:
    """The learning curve per env step, with a rolling mean over ``window`` env steps."""
    n = len(curve.reward[0])
    frame = pd.DataFrame({"steps": curve.steps})
    for i in range(n):
        frame[f"reward_{i}"] = [r[i] for r in curve.reward]
        frame[f"log10_multiplier_{i}"] = [m[i] for m in curve.log_multiplier]
    smooth = frame.drop(columns="steps").rolling(window, min_periods=1).mean().add_suffix("_mean")
    return pd.concat([frame, smooth], axis=1)


def plot_curve(frame: pd.DataFrame, n: int, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for i in range(n):
        top.plot(frame["steps"], frame[f"reward_{i}_mean"], label=f"agent {i}")
        bottom.plot(frame["steps"], frame[f"log10_multiplier_{i}_mean"], label=f"agent {i}")
    bottom.axhline(0.0, color="k", lw=0.8, ls=":")
    top.set_ylabel("mean reward u_i / s_i")
    bottom.set_ylabel("mean log10 lambda_i")
    bottom.set_xlabel("agent steps")
    top.legend(fontsize=8)
    top.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    args = parse_args(argv)
    console = Console()
    torch.set_num_threads(1)
    config = {"scenario": args.scenario, "n_agents": args.agents, "variant": args.variant}
    if options := mechanism_options(args):
        config["mechanism_options"] = options
    start = time.perf_counter()
    training = train(
        args.steps, independent=args.independent, seed=args.seed, copies=args.copies, workers=args.workers,
        tensorboard=args.tensorboard, progress_bar=not args.no_progress, **config,
    )  # fmt: skip
    elapsed = time.perf_counter() - start
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if training.independent:
        for i, model in enumerate(training.models):
            model.save(out / f"agent_{i}.zip")
    else:
        training.models[0].save(out / "model.zip")

    env = aam_vcg_env.parallel_env(**config)
    observations, _ = env.reset(seed=args.seed)
    learned = []
    for i, agent in enumerate(env.possible_agents):
        action, _ = training.model_of(i).predict(observations[agent], deterministic=True)
        learned.append(float(env.codec.to_multiplier(np.asarray(action), agent)[0]))
    learned = np.array(learned)
    frame = curve_frame(training.curve)
    frame.to_csv(out / "curve.csv", index=False)
    mode = "independent" if training.independent else "shared"
    title = f"{env.problem.name} - {args.variant} - PPO ({mode}), {args.steps} steps, seed {args.seed}"
    plot_curve(frame, env.n_agents, title, out / "learning_curve.png")

    table = Table(title=f"{env.problem.name} - {args.variant} - {mode} PPO, {args.steps} agent steps")
    for column in ("agent", "learned lambda", "log10 lambda", "gain of best response", "(truthful profile)"):
        table.add_column(column, justify="right")
    results = {"learned": None, "truthful": None}
    if not args.no_nashconv:
        results = {"learned": nash_conv(env, learned), "truthful": nash_conv(env)}
    for i in range(env.n_agents):
        gains = [f"{r.gains[i]:,.4g}" if r is not None else "-" for r in (results["learned"], results["truthful"])]
        table.add_row(f"{i}", f"{learned[i]:.4g}", f"{np.log10(learned[i]):+.3f}", *gains)
    console.print(table)
    summary = {"scenario": env.problem.name, "variant": args.variant, "steps": args.steps, "mode": mode,
               "seed": args.seed, "multipliers": learned.tolist(), "seconds": round(elapsed, 1)}  # fmt: skip
    for name, r in results.items():
        if r is not None:
            summary[f"nash_conv_{name}"] = r.nash_conv
            summary[f"nash_conv_rel_{name}"] = r.nash_conv_rel
            summary[f"gains_{name}"] = r.gains.tolist()
            console.print(f"NashConv of the {name} profile: {r.nash_conv:,.4g} ({r.nash_conv_rel:.3g} of sum |u_i|)")
    (out / "profile.json").write_text(json.dumps(summary, indent=2) + "\n")
    console.print(f"{args.steps} agent steps in {elapsed:.1f} s; model, profile.json and learning_curve.png in {out}")


if __name__ == "__main__":
    main()
