"""Rollout speedup of SuperSuit's multiprocessing (``agents.marl.make_vec_env(workers=...)``).

Steps ``copies`` copies of the ParallelEnv with fresh random continuous reports at every step
(so every step is a new mechanism run, no outcome-cache hits), in this process (``workers=0``)
and in ``workers`` processes, alternating the two settings ``--repeats`` times in the same run so
that both see the same machine load. Prints the env steps per second and the speedup, and writes
a JSON with the numbers and the load averages.

    python benchmarks/marl_vec_speedup.py --scenario compact --agents 3 --variant P4 --steps 40
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from agents.marl import make_vec_env


def measure(workers: int, copies: int, steps: int, seed: int, config: dict) -> float:
    """Seconds for ``steps`` vector steps after two warm-up steps (solver builds in every process)."""
    venv = make_vec_env(copies=copies, workers=workers, seed=seed, **config)
    rng = np.random.default_rng(seed)
    shape = (venv.num_envs, *venv.action_space.shape)
    venv.reset()
    for _ in range(2):
        venv.step(rng.uniform(-1, 1, shape).astype(np.float32))
    start = time.perf_counter()
    for _ in range(steps):
        venv.step(rng.uniform(-1, 1, shape).astype(np.float32))
    elapsed = time.perf_counter() - start
    venv.close()
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="compact")
    parser.add_argument("--agents", type=int, default=3)
    parser.add_argument("--variant", default="P4")
    parser.add_argument("--copies", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--steps", type=int, default=40, help="timed vector steps per measurement")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default="benchmarks/results/marl_vec_speedup.json")
    args = parser.parse_args()
    config = {"scenario": args.scenario, "n_agents": args.agents, "variant": args.variant}
    times: dict[int, list[float]] = {0: [], args.workers: []}
    loads = [os.getloadavg()]
    for r in range(args.repeats):
        for workers in (0, args.workers):
            times[workers].append(measure(workers, args.copies, args.steps, r, config))
            loads.append(os.getloadavg())
            print(f"repeat {r}: workers={workers}: {times[workers][-1]:.1f} s for {args.steps} steps", flush=True)
    one, many = float(np.median(times[0])), float(np.median(times[args.workers]))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    result = {
        "config": config, "copies": args.copies, "workers": args.workers, "steps": args.steps, "commit": commit,
        "seconds": {str(k): v for k, v in times.items()}, "median_seconds_1_process": one,
        "median_seconds_workers": many, "speedup": one / many, "load_averages": loads, "cpus": os.cpu_count(),
    }  # fmt: skip
    print(f"speedup with {args.workers} workers: {one / many:.2f}x (median of {args.repeats}; load {loads[-1]})")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
