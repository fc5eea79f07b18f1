"""Plot mechanism, critical-path and Stage-1 time against N from ``aam-vcg bench`` JSON files, with the fitted
growth exponent ``b`` of ``time = a N^b`` (least squares in log-log).

    python benchmarks/plot_bench.py benchmarks/results/bench-2026-12-16-inter-default.json [...] \\
        [--variant P4] --out benchmarks/results/bench-2026-12-16-time-vs-n.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402


def growth_exponent(n: np.ndarray, seconds: np.ndarray) -> float:
    """``b`` of the least-squares fit ``log t = log a + b log N``."""
    return float(np.polyfit(np.log(n), np.log(seconds), 1)[0])


def load_rows(paths: list[Path], variant: str = "P4") -> list[dict]:
    """The ``variant`` rows (rows of older files without a variant are P4's), one per N."""
    rows = {}
    for path in paths:
        for row in json.loads(path.read_text())["rows"]:
            if row.get("variant", "P4") == variant:
                rows[row["n_agents"]] = row  # a later file wins for the same N
    return [rows[n] for n in sorted(rows)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--variant", default="P4", help="the variant's rows (default P4)")
    args = parser.parse_args(argv)
    rows = load_rows(args.json, args.variant)
    n = np.array([r["n_agents"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(6, 4))
    curves = (
        ("mechanism_s", f"{args.variant} mechanism with transfers"),
        ("critical_path_s", "critical path (a worker per pipeline)"),
        ("stage1_s", "Stage 1 (allocation)"),
    )
    for key, label in curves:
        t = np.array([np.nan if r.get(key) is None else r[key] for r in rows], dtype=float)
        if not np.all(np.isfinite(t)):  # P6 has no Stage 1 on the reports; older files no critical path
            continue
        ax.loglog(n, t, "o-", label=f"{label}: ~N^{growth_exponent(n, t):.1f}")
        print(f"{key}: growth exponent {growth_exponent(n, t):.2f}")
    base = [(r["n_agents"], r["baseline_stage1_s"]) for r in rows if r.get("baseline_stage1_s")]
    if base:
        ax.loglog(*zip(*base, strict=True), "s--", label="Opti baseline Stage 1")
    ax.set_xlabel("agents N")
    ax.set_ylabel("seconds")
    ax.set_xticks(n, [str(int(v)) for v in n])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"plot: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
