"""Benchmark of the full P4 mechanism (the same harness as ``aam-vcg bench``).

    python benchmarks/bench_mechanism.py                     # N = 3, 5; JSON in benchmarks/results/
    python benchmarks/bench_mechanism.py --agents 2,3,4,5,6,7,8,9,10 --repeats 3
    python benchmarks/bench_mechanism.py --workers 2         # leave-one-out runs in 2 processes

Each row: the mechanism's median wall time with built solvers, the per-stage medians, one
agent-level QP, and the straightforward Opti baseline of Stage 1 (rebuilt, cold start) beside
the paper's Table I.
"""

from __future__ import annotations

import sys
from pathlib import Path

from aam_vcg_env.cli import main

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--json" not in args:
        out = Path(__file__).parent / "results" / "bench.json"
        args += ["--json", str(out)]
    raise SystemExit(main(["bench", *args]))
