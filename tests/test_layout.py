"""The package layout (DESIGN section 2): imports flow one way, ``planners <- aam_vcg_env <- agents <-
examples``; importing the planner or its scenarios loads no gym, plotting or terminal library; no
module is over 350 lines without a reason in its opening docstring.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("planners", "aam_vcg_env", "agents")
#: top-level modules each part must not import (statically, anywhere in its files)
FORBIDDEN = {
    "planners": {"aam_vcg_env", "agents", "examples", "benchmarks", "gymnasium", "pettingzoo", "matplotlib", "rich"},
    "aam_vcg_env": {"agents", "examples", "benchmarks"},
    "agents": {"examples", "benchmarks"},
}
MAX_LINES = 350


def modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_flow_one_way(package):
    wrong = {
        str(path.relative_to(ROOT)): sorted(imported_roots(path) & FORBIDDEN[package]) for path in modules(package)
    }
    assert not {k: v for k, v in wrong.items() if v}


def test_nothing_imports_examples_or_benchmarks():
    for folder in ("examples", "benchmarks", "tests"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            assert not imported_roots(path) & {"examples", "benchmarks"}, path


def test_planner_and_scenarios_load_no_gym_plotting_or_terminal_library():
    code = (
        "import planners, sys; from planners import scenarios; scenarios.get('paper-nominal'); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in {'gymnasium','pettingzoo','matplotlib','rich'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("package", [*PACKAGES, "tests"])
def test_long_modules_say_why(package):
    """A module over 350 lines says why in its opening docstring (a line starting ``Over 350 lines:``)."""
    long = []
    for path in sorted((ROOT / package).rglob("*.py")):
        text = path.read_text()
        if text.count("\n") > MAX_LINES and "Over 350 lines:" not in (ast.get_docstring(ast.parse(text)) or ""):
            long.append(str(path.relative_to(ROOT)))
    assert not long
