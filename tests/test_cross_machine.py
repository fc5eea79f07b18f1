"""``benchmarks/cross_machine.py`` and its shim, run as a user runs them (a subprocess): the emulated
set-up really loads PIQP's other module and turns numpy's SIMD kernels off in the worker processes,
and the nominal case's numbers agree with the native run within the tolerance the regression test
uses for it (the figure the README states, measured again)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import reference_outcomes as refs

ROOT = Path(__file__).resolve().parents[1]
#: a stored measurement from another machine (an Intel Xeon with AVX-512; its set-ups native, avx2, generic)
OTHER = ROOT / "benchmarks" / "results" / "cross-machine-2026-12-18-5701113.json"


def test_the_generic_set_up_runs_and_agrees_within_the_stated_tolerance(tmp_path):
    """``generic`` (PIQP's module without AVX, every numpy SIMD kernel off) runs on any CPU."""
    out = tmp_path / "cross.json"
    command = [sys.executable, str(ROOT / "benchmarks" / "cross_machine.py"), "--setups", "native,generic"]
    command += ["--variants", "P2", "--seeds", "", "--json", str(out), "--references", "--against", str(OTHER)]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    data = json.loads(out.read_text())
    generic = data["setups"]["generic"]
    assert generic["env"]["AAM_VCG_PIQP_ISA"] == "generic" and generic["versions"]["piqp_instruction_set"] == "generic"
    assert generic["versions"]["numpy_simd"] == []
    assert data["cases"] == ["nominal-P2"] and data["outcomes"]["generic"]["nominal-P2"]["status"] == "ok"
    (row,) = data["differences"]
    assert row["exact"] == []
    limits = refs.load_tolerances()["cases"]["nominal-P2"]["limits"]
    for quantity in refs.QUANTITIES:
        assert row[quantity] <= limits[quantity], (quantity, row[quantity], limits[quantity])
    assert "| nominal-P2 | generic | yes |" in result.stdout
    # --references: this machine's native run against the stored reference (made on another machine
    # or this one), within the regression test's tolerance, every quantity
    (stored,) = data["against_references"]["differences"]
    assert stored["case"] == "nominal-P2" and stored["exact"] == []
    for quantity in refs.QUANTITIES:
        assert stored[quantity] <= limits[quantity], (quantity, stored[quantity], limits[quantity])
    # --against: every set-up here against every set-up of the stored measurement, on the one common case
    pairs = {(p["here"], p["there"]): p for p in data["against"]["pairs"]}
    assert set(pairs) == {(here, there) for here in ("native", "generic") for there in ("native", "avx2", "generic")}
    assert all(p["cases"] == 1 and p["valuation"] <= limits["valuation"] for p in pairs.values())
    assert "against the regression references" in result.stdout and "| native | avx2 | 1 |" in result.stdout


def test_an_unknown_set_up_is_refused(tmp_path):
    command = [sys.executable, str(ROOT / "benchmarks" / "cross_machine.py"), "--setups", "native,arm"]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "--setups" in result.stderr
