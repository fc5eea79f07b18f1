"""One figure of the multi-agent learning curves of several ``examples/marl_ppo.py`` runs (their ``curve.csv``).

python benchmarks/marl_curves.py benchmarks/results/marl/P1 benchmarks/results/marl/P4 benchmarks/results/marl/P6
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="output folders of examples/marl_ppo.py")
    parser.add_argument("--out", default="benchmarks/results/marl/learning_curves.png")
    args = parser.parse_args()
    fig, axes = plt.subplots(2, len(args.runs), figsize=(4.2 * len(args.runs), 5.5), sharex=True, squeeze=False)
    for col, run in enumerate(args.runs):
        frame = pd.read_csv(Path(run) / "curve.csv")
        meta = json.loads((Path(run) / "profile.json").read_text())
        n = sum(c.startswith("reward_") and c.endswith("_mean") for c in frame.columns)
        for i in range(n):
            axes[0, col].plot(frame["steps"], frame[f"reward_{i}_mean"], label=f"agent {i}")
            axes[1, col].plot(frame["steps"], frame[f"log10_multiplier_{i}_mean"], label=f"agent {i}")
        axes[1, col].axhline(0.0, color="k", lw=0.8, ls=":")
        axes[0, col].set_title(
            f"{meta['scenario']} {meta['variant']} ({meta['mode']} PPO, seed {meta['seed']})", fontsize=9
        )
        axes[1, col].set_xlabel("agent steps")
    axes[0, 0].set_ylabel("reward u_i / s_i")
    axes[1, 0].set_ylabel("log10 lambda_i")
    fig.suptitle("means over a window of 20 env steps", fontsize=9)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(args.out)


if __name__ == "__main__":
    main()
