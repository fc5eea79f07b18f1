"""Rollout speedup of SuperSuit's multiprocessing (``agents.marl.make_vec_env(workers=...)``).

Steps ``copies`` copies of the ParallelEnv with fresh random continuous reports at every step
(so every step is a new mechanism run, no outcome-cache hits), in this process (``workers=0``)
and in ``workers`` processes, alternating the two settings ``--repeats`` times in the same run so
that both see the same machine load. Prints the speedup and a control (a pure-Python busy loop in
1 and 2 processes: the most any 2-process code can gain here now), and writes a JSON with the
numbers and the load averages.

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


def _busy(_: int) -> float:
    start, x = time.perf_counter(), 0
    for i in range(15_000_000):
        x += i
    return time.perf_counter() - start


def control_ratio() -> float:
    """Throughput of 2 processes over 1 for a pure-Python busy loop: what the machine gives this session now."""
    from multiprocessing import Pool

    one = _busy(0)
    with Pool(2) as pool:
        start = time.perf_counter()
        pool.map(_busy, [0, 1])
        two = time.perf_counter() - start
    return 2 * one / two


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
    control = control_ratio()
    one, many = float(np.median(times[0])), float(np.median(times[args.workers]))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    result = {
        "config": config, "copies": args.copies, "workers": args.workers, "steps": args.steps, "commit": commit,
        "seconds": {str(k): v for k, v in times.items()}, "median_seconds_1_process": one,
        "median_seconds_workers": many, "speedup": one / many, "load_averages": loads, "cpus": os.cpu_count(),
        "control_busy_loop_2_processes_over_1": control,
    }  # fmt: skip
    print(f"speedup with {args.workers} workers: {one / many:.2f}x (median of {args.repeats}; load {loads[-1]})")
    print(f"control: a busy loop in 2 processes gives {control:.2f}x the throughput of 1 on this machine now")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
