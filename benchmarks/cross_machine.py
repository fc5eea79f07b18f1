"""How far the mechanism's numbers agree across machines, measured on this one by emulating others.

    python benchmarks/cross_machine.py [--setups native,avx2,generic] [--seeds 0,1,2,3,4] [--jobs 1]

The last digits of a run depend on the CPU's floating-point paths, through two runtime dispatches:
PIQP's Python package loads a compiled module by the CPU's instruction set (AVX-512, AVX2 or
neither) and numpy picks SIMD kernels by CPU features. Each *set-up* below fixes both the way
another machine would, in fresh processes (spawned leave-one-out workers included):

- ``native``: this machine's own choice (the reference);
- ``avx2``: PIQP's AVX2 module (``benchmarks/isa_shim``, ``AAM_VCG_PIQP_ISA=avx2``) and numpy's
  AVX-512 kernels off (``NPY_DISABLE_CPU_FEATURES``): a CPU with AVX2 and without AVX-512. On the
  Intel Xeon this was written on it reproduces an AMD EPYC's social valuation of the nominal case
  to the last digit;
- ``generic``: PIQP's module without AVX and every numpy SIMD kernel above the build's baseline off.

Every set-up runs the cases (``paper-nominal`` with the paper's misreport under every variant; the
Monte Carlo protocol's draws ``--seeds`` with their x100 misreporter under ``--mc-variants``), and
each outcome is compared with the ``native`` one (:func:`planners.outcome.outcome_differences`):
``V``, transfers and utilities relative to ``|V|``, positions and safety margins in metres, and
whether the status, verdict, central calls, passing order and pivot sources are the same. The
table is printed and the whole measurement (versions, CPU, every difference) written as JSON
(default ``benchmarks/results/cross-machine-<date>-<commit>.json``).

Two comparisons with another, real machine (run this where the other measurement was not made):

- ``--references``: the reference set-up's outcomes against the regression references
  (``tests/data/references``, made on the machine their ``made_with`` names), every quantity of
  the table, for the cases both have;
- ``--against FILE``: every set-up's ``V`` against every set-up's ``V`` in another machine's
  measurement (its JSON keeps ``V`` per case), the largest relative difference per pair: a native
  run here that matches an emulation there to the last digit shows the emulation is that machine.

``--worker DIR`` is the child's mode: run every case in this process and write each outcome JSON into ``DIR``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIM = Path(__file__).resolve().parent / "isa_shim"
#: the set-ups: PIQP's module (``benchmarks/isa_shim``) and which of numpy's dispatch targets to turn off
SETUPS = {
    "native": {"piqp": "native", "numpy_off": lambda targets: []},
    "avx2": {"piqp": "avx2", "numpy_off": lambda targets: [t for t in targets if "AVX512" in t or t == "X86_V4"]},
    "generic": {"piqp": "generic", "numpy_off": lambda targets: list(targets)},
}
#: the differences of the table, and their units
COLUMNS = (("valuation", "of V"), ("transfer", "of V"), ("utility", "of V"), ("position", "m"), ("margin", "m"))


def numpy_targets() -> list[str]:
    """numpy's SIMD dispatch targets on this machine (what ``NPY_DISABLE_CPU_FEATURES`` can turn off)."""
    code = "import json, planners.outcome as o; print(json.dumps(o.software_versions()['numpy_simd']))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=clean_env())
    return json.loads(out.stdout)


def clean_env() -> dict[str, str]:
    """This process's environment without the variables a set-up sets."""
    env = dict(os.environ)
    for name in ("AAM_VCG_PIQP_ISA", "NPY_DISABLE_CPU_FEATURES"):
        env.pop(name, None)
    return env


def setup_env(name: str, targets: list[str]) -> dict[str, str]:
    env = clean_env()
    setup = SETUPS[name]
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(SHIM), str(ROOT), env.get("PYTHONPATH")]))
    env["AAM_VCG_PIQP_ISA"] = setup["piqp"]
    off = setup["numpy_off"](targets)
    if off:
        env["NPY_DISABLE_CPU_FEATURES"] = ",".join(off)
    return env


def cases(variants: list[str], seeds: list[int], mc_variants: list[str]):
    """``(name, problem, multipliers, variant)`` of every case."""
    from planners import scenarios

    nominal = scenarios.get("paper-nominal")
    for variant in variants:
        yield f"nominal-{variant}", nominal, scenarios.nominal_multipliers(), variant
    for seed in seeds:
        problem, liar = scenarios.montecarlo_case(seed)
        lam = [1.0] * problem.n_agents
        lam[liar] = scenarios.NOMINAL_MISREPORT
        for variant in mc_variants:
            yield f"montecarlo-{seed}-{variant}", problem, lam, variant


def worker(directory: Path, variants: list[str], seeds: list[int], mc_variants: list[str]) -> None:
    import planners
    from planners.outcome import software_versions

    for name, problem, lam, variant in cases(variants, seeds, mc_variants):
        started = time.perf_counter()
        outcome = planners.run(problem, lam, variant)
        outcome.save_json(directory / f"{name}.json")
        print(f"{name}: {outcome.status.value} in {time.perf_counter() - started:.1f} s", file=sys.stderr, flush=True)
    (directory / "versions.json").write_text(json.dumps(software_versions()))


def run_setup(name: str, targets: list[str], args, directory: Path) -> dict:
    directory.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, __file__, "--worker", str(directory), "--variants", args.variants]
    command += ["--seeds", args.seeds, "--mc-variants", args.mc_variants]
    started = time.perf_counter()
    env = setup_env(name, targets)
    subprocess.run(command, env=env, check=True)
    versions = json.loads((directory / "versions.json").read_text())
    expected = None if SETUPS[name]["piqp"] == "native" else SETUPS[name]["piqp"]
    if expected is not None and versions["piqp_instruction_set"] != expected:
        raise SystemExit(f"set-up {name}: PIQP loaded {versions['piqp_instruction_set']}, expected {expected}")
    off = set(SETUPS[name]["numpy_off"](targets))
    if off & set(versions["numpy_simd"]):
        raise SystemExit(f"set-up {name}: numpy still uses {sorted(off & set(versions['numpy_simd']))}")
    return {
        "env": {k: env[k] for k in ("AAM_VCG_PIQP_ISA", "NPY_DISABLE_CPU_FEATURES") if k in env},
        "versions": versions,
        "seconds": round(time.perf_counter() - started, 1),
    }


def commit() -> str | None:
    out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or None


def cpu_model() -> str | None:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return None
    flags = next((line.split(":", 1)[1].split() for line in lines if line.startswith("flags")), [])
    model = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), None)
    return f"{model} ({', '.join(f for f in ('avx2', 'avx512f') if f in flags) or 'no AVX2'})"


def table(rows: list[dict]) -> str:
    head = "| case | set-up | same status, verdict, calls, order | " + " | ".join(
        f"{name} ({unit})" for name, unit in COLUMNS
    )
    lines = [head + " |", "| --- | --- | --- |" + " ---: |" * len(COLUMNS)]
    for row in rows:
        same = "yes" if not row["exact"] else "no: " + ", ".join(row["exact"])
        values = " | ".join(f"{row[name]:.1e}" for name, _ in COLUMNS)
        lines.append(f"| {row['case']} | {row['setup']} | {same} | {values} |")
    return "\n".join(lines)


def against_references(outcomes: dict[str, dict]) -> dict:
    """``outcomes`` (one set-up's, by case) against the regression references of the same cases."""
    sys.path.insert(0, str(ROOT / "tests"))
    import reference_outcomes as refs

    from planners.outcome import outcome_differences

    rows, made = [], {}
    for case in refs.CASES:
        if case not in outcomes:
            continue
        stored = refs.load(case)
        made[case] = {k: stored["made_with"].get(k) for k in ("commit", "cpu")}
        rows.append({"case": case, **outcome_differences(stored["outcome"], outcomes[case])})
    return {"made_with": made, "differences": rows}


def references_table(result: dict) -> str:
    lines = ["", "against the regression references (tests/data/references):", "| case | made on | same | "]
    lines[-1] += " | ".join(f"{name} ({unit})" for name, unit in COLUMNS) + " |"
    lines.append("| --- | --- | --- |" + " ---: |" * len(COLUMNS))
    for row in result["differences"]:
        made = result["made_with"][row["case"]]
        same = "yes" if not row["exact"] else "no: " + ", ".join(row["exact"])
        values = " | ".join(f"{row[name]:.1e}" for name, _ in COLUMNS)
        lines.append(f"| {row['case']} | {made['cpu']} at {made['commit']} | {same} | {values} |")
    return "\n".join(lines)


def against_measurement(outcomes: dict[str, dict], other: dict, name: str) -> dict:
    """The largest ``|V - V'| / |V'|`` over the common cases, for every set-up here against every
    set-up of ``other`` (another machine's measurement JSON)."""
    pairs = []
    for here, by_case in outcomes.items():
        for there, theirs in other["outcomes"].items():
            common = [case for case in by_case if case in theirs]
            if not common:
                continue
            gaps = [
                abs(by_case[c]["social_valuation"] - theirs[c]["social_valuation"]) / abs(theirs[c]["social_valuation"])
                for c in common
            ]
            pairs.append({"here": here, "there": there, "cases": len(common), "valuation": max(gaps)})
    return {"measurement": name, "cpu": other.get("cpu"), "commit": other.get("commit"), "pairs": pairs}


def against_table(result: dict) -> str:
    lines = ["", f"V against {result['measurement']} ({result['cpu']} at {result['commit']}):"]
    lines += ["| here | there | cases | largest V difference (of V) |", "| --- | --- | ---: | ---: |"]
    lines += [f"| {p['here']} | {p['there']} | {p['cases']} | {p['valuation']:.1e} |" for p in result["pairs"]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setups", default="native,avx2,generic", help="comma-separated; the first is the reference")
    parser.add_argument("--variants", default="P1,P2,P3,P4,P5,P6", help="variants of the nominal case")
    parser.add_argument("--seeds", default="0,1,2,3,4", help="Monte Carlo draws (comma-separated; empty: none)")
    parser.add_argument("--mc-variants", default="P4,P6", help="variants of the Monte Carlo draws")
    parser.add_argument("--jobs", type=int, default=1, help="set-ups run at once (each is one process)")
    parser.add_argument("--json", type=Path, default=None, help="where to write the measurement")
    parser.add_argument("--keep", type=Path, default=None, help="keep every outcome JSON under this directory")
    parser.add_argument("--references", action="store_true", help="compare with tests/data/references too")
    parser.add_argument("--against", type=Path, default=None, help="another machine's measurement JSON")
    parser.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    variants = [v for v in args.variants.split(",") if v]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    mc_variants = [v for v in args.mc_variants.split(",") if v]
    if args.worker is not None:
        worker(args.worker, variants, seeds, mc_variants)
        return 0
    setups = args.setups.split(",")
    unknown = [s for s in setups if s not in SETUPS]
    if unknown or len(setups) < 2:
        parser.error(f"--setups: at least two of {sorted(SETUPS)}, got {args.setups!r}")
    other = None
    if args.against is not None:
        if not args.against.is_file():
            parser.error(f"--against: no file {args.against}")
        other = json.loads(args.against.read_text())
    targets = numpy_targets()
    from planners.outcome import outcome_differences

    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        with ThreadPoolExecutor(max(1, args.jobs)) as pool:
            futures = {name: pool.submit(run_setup, name, targets, args, base / name) for name in setups}
            info = {name: future.result() for name, future in futures.items()}
        names = [name for name, *_ in cases(variants, seeds, mc_variants)]
        outcomes = {
            setup: {case: json.loads((base / setup / f"{case}.json").read_text()) for case in names} for setup in setups
        }
    reference, rows = setups[0], []
    for setup in setups[1:]:
        for case in names:
            diff = outcome_differences(outcomes[reference][case], outcomes[setup][case])
            rows.append({"case": case, "setup": setup, **diff})
    agreeing = [row for row in rows if not row["exact"]]
    largest = {name: max((row[name] for row in agreeing), default=None) for name, _ in COLUMNS}
    largest.update({name: max((row[name] for row in agreeing), default=None) for name in ("velocity", "mixing")})
    changed = [f"{row['case']} ({row['setup']}: {', '.join(row['exact'])})" for row in rows if row["exact"]]
    print(table(rows))
    print(f"\nlargest difference from {reference} over the {len(agreeing)} of {len(rows)} comparisons with the same")
    print("status, verdict, central calls, passing order and pivot sources:")
    print(
        "  " + ", ".join(f"{name} {largest[name]:.1e} ({unit})" for name, unit in COLUMNS if largest[name] is not None)
    )
    if changed:
        print("different status, verdict, calls, order or pivot sources: " + "; ".join(changed))
    extra = {}
    if args.references:
        extra["against_references"] = against_references(outcomes[reference])
        print(references_table(extra["against_references"]))
    if other is not None:
        extra["against"] = against_measurement(outcomes, other, str(args.against))
        print(against_table(extra["against"]))
    when = datetime.date.today().isoformat()
    path = args.json or ROOT / "benchmarks" / "results" / f"cross-machine-{when}-{commit() or 'unknown'}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    result = {
        "command": "python benchmarks/cross_machine.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "date": when,
        "commit": commit(),
        "cpu": cpu_model(),
        "reference": reference,
        "setups": info,
        "cases": names,
        "largest": largest,
        "changed": changed,
        "differences": rows,
        "outcomes": {
            setup: {
                case: {
                    "status": data["status"],
                    "social_valuation": data["social_valuation"],
                    "seconds": data["timings"].get("total_s"),
                }
                for case, data in outcomes[setup].items()
            }
            for setup in setups
        },
        **extra,
    }
    path.write_text(json.dumps(result, indent=1))
    print(f"written {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
