"""Choose PIQP's compiled module by an environment variable, to emulate another CPU on this one.

PIQP's Python package picks one of its compiled modules by the CPU it runs on: ``piqp_python_avx512``
when the CPU has AVX-512F, else ``piqp_python_avx2`` when it has AVX2, else ``piqp_python``. Their
floating-point paths differ, so the mechanism's numbers differ in their last digits from one CPU
family to another. With this directory on ``PYTHONPATH``, Python imports this file at start-up (the
``sitecustomize`` hook of the standard ``site`` module) in every process, the spawned workers of the
leave-one-out pipelines and of pytest-xdist included, and ``AAM_VCG_PIQP_ISA`` selects the module:

- ``native`` (or unset): PIQP's own choice;
- ``avx2``: the AVX2 module, as on a CPU with AVX2 and without AVX-512 (e.g. AMD EPYC Zen 2/3);
- ``generic``: the module without AVX, as on an older x86-64 CPU.

It works by putting a stand-in for ``piqp.instruction_set`` (the flags PIQP reads) into
``sys.modules`` before PIQP is imported. numpy's own dispatch has its switch already:
``NPY_DISABLE_CPU_FEATURES=X86_V4,AVX512_ICL,AVX512_SPR`` turns off its AVX-512 paths.
``benchmarks/cross_machine.py`` combines the two; by hand, e.g.::

    PYTHONPATH=benchmarks/isa_shim AAM_VCG_PIQP_ISA=avx2 NPY_DISABLE_CPU_FEATURES=X86_V4,AVX512_ICL,AVX512_SPR \\
        .venv/bin/python -m pytest -n 2

The outcome JSON records the module PIQP loaded (``versions.piqp_instruction_set``), so a run shows
the set-up it ran under. A measurement tool, not package code: nothing in ``planners`` imports it
(and while this directory is on ``PYTHONPATH`` it stands in for any other ``sitecustomize``).
"""

import os
import sys
import types

_FLAGS = {"avx2": {"avx2": True, "avx512f": False}, "generic": {"avx2": False, "avx512f": False}}
_choice = os.environ.get("AAM_VCG_PIQP_ISA", "native")


def _cpu_flags() -> set[str] | None:
    """The CPU's flags (Linux), or None where they cannot be read."""
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            return next((set(line.split(":", 1)[1].split()) for line in cpuinfo if line.startswith("flags")), None)
    except OSError:
        return None


if _choice in _FLAGS:
    _flags = _cpu_flags()
    if _choice == "avx2" and _flags is not None and "avx2" not in _flags:
        raise SystemExit("AAM_VCG_PIQP_ISA=avx2: this CPU has no AVX2 (PIQP's AVX2 module would not run)")
    sys.modules["piqp.instruction_set"] = types.SimpleNamespace(**_FLAGS[_choice])
elif _choice != "native":
    raise SystemExit(f"AAM_VCG_PIQP_ISA: expected one of native, avx2, generic; got {_choice!r}")
