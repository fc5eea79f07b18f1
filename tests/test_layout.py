"""The package layout: imports flow one way, ``planners <- aam_vcg_env <- agents <- examples``; inside
``planners/`` each room (geometry, solvers, stage1, corridors, mechanism, baselines, scenarios, the
independent safety check) imports only the rooms below it; every solver setting is written once, in
``planners/solvers/settings.py``; importing the planner or its scenarios loads no gym, plotting or
terminal library; no module is over 350 lines without a reason in its opening docstring.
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


# -- solver settings: each written once, in planners/solvers/settings.py ------------------------------
SETTINGS = ROOT / "planners" / "solvers" / "settings.py"
#: the rooms whose modules build or call solvers: none of them writes a settings value as a literal
SOLVER_ROOMS = ("solvers", "stage1", "corridors", "baselines")
#: literals in those rooms that equal a settings value by coincidence (module, value): why
COINCIDENCES = {
    ("planners/stage1/initial_guess.py", 1e-09): "the rounding slack of a ceil on a step count",
    ("planners/solvers/piqp_sparse.py", 1000.0): "seconds to milliseconds in a log line",
}
#: values too common to say anything (0, 1, 2: indices, signs, halves)
TRIVIAL = {0, 1, 2}


def numeric_literals(path: Path) -> list[tuple[float, int]]:
    return [
        (node.value, node.lineno)
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Constant) and type(node.value) in (int, float)
    ]


def solver_option_names() -> set[str]:
    """The option names the settings module sets: its dicts' keys (``ipopt.tol`` counts as ``tol``
    too) and the ``(name, value)`` pairs of its QP profiles."""
    names = set()
    for node in ast.walk(ast.parse(SETTINGS.read_text())):
        keys = []
        if isinstance(node, ast.Dict):
            keys = node.keys
        elif isinstance(node, ast.Tuple) and len(node.elts) == 2:
            keys = node.elts[:1]
        for key in keys:
            if isinstance(key, ast.Constant) and isinstance(key.value, str):
                names.update({key.value, key.value.split(".")[-1]})
    return names - {"print_time", "verbose", "sb", "print_level", "name", "backend", "piqp", "ipopt"}


def literal_options(path: Path, names: set[str]) -> list[str]:
    """Solver options of ``names`` given a literal value in ``path``: dict entries, keyword arguments
    and attribute assignments (``{"eps_abs": 1e-8}``, ``f(max_iter=500)``, ``s.reg_lower_limit = 1e-8``)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        pairs = []
        if isinstance(node, ast.Dict):
            pairs = [(k.value, v) for k, v in zip(node.keys, node.values, strict=True) if isinstance(k, ast.Constant)]
        elif isinstance(node, ast.Call):
            pairs = [(k.arg, k.value) for k in node.keywords if k.arg]
        elif isinstance(node, ast.Assign):
            pairs = [(t.attr, node.value) for t in node.targets if isinstance(t, ast.Attribute)]
        for name, value in pairs:
            if not isinstance(name, str) or not isinstance(value, ast.Constant) or isinstance(value.value, bool):
                continue
            if (name in names or name.split(".")[-1] in names) and isinstance(value.value, (int, float)):
                found.append(f"{path.relative_to(ROOT)}:{value.lineno} {name}={value.value!r}")
    return found


def test_no_module_writes_a_solver_option_as_a_literal():
    names = solver_option_names()
    assert {"reg_lower_limit", "eps_abs", "tol", "max_iter", "mumps_pivot_order"} <= names
    found = [
        hit
        for package in PACKAGES
        for path in modules(package)
        if path != SETTINGS
        for hit in literal_options(path, names)
    ]
    assert not found


def test_the_solver_rooms_take_every_settings_value_from_the_settings_module():
    values = {v for v, _ in numeric_literals(SETTINGS)} - TRIVIAL
    assert {1e-8, 1e-9, 20, 500, 100, 1000, 3000} <= values
    found = []
    for room in SOLVER_ROOMS:
        for path in modules(f"planners/{room}"):
            name = str(path.relative_to(ROOT))
            if path == SETTINGS:
                continue
            found += [
                f"{name}:{line} {v!r}"
                for v, line in numeric_literals(path)
                if v in values and (name, v) not in COINCIDENCES
            ]
    assert not found


# -- the rooms inside planners/ --------------------------------------------------------------------
#: the data every stage shares (top-level modules of planners/, and the solver settings)
CORE = (
    "planners.errors",
    "planners.status",
    "planners.variants",
    "planners.problem",
    "planners.options",
    "planners.results",
    "planners.cost",
    "planners.cache",
    "planners.serialization",
    "planners.solvers.settings",
)
#: what each room of planners/ may import from planners (module prefixes); the mechanism/ room and
#: the package's __init__ may import anything
ROOM_IMPORTS = {
    "planners/geometry": ("planners.problem", "planners.errors", "planners.geometry"),
    # the independent check: geometry only, so it shares no code with a solver
    "planners/safety.py": ("planners.problem", "planners.geometry"),
    "planners/solvers": ("planners.problem", "planners.errors", "planners.results", "planners.solvers"),
    "planners/stage1": (*CORE, "planners.geometry", "planners.solvers", "planners.stage1"),
    "planners/corridors": (*CORE, "planners.geometry", "planners.solvers", "planners.corridors"),
    "planners/baselines": (*CORE, "planners.geometry", "planners.solvers"),
    "planners/scenarios": (
        "planners.errors",
        "planners.problem",
        "planners.serialization",
        "planners.scenarios",
        "planners.streams.data",
    ),  # fmt: skip
    # stream data is scenario data: what the stream files and families build
    "planners/streams/data.py": ("planners.errors", "planners.problem", "planners.serialization"),
    "planners/outcome.py": (*CORE, "planners.safety"),
    **{module.replace(".", "/") + ".py": CORE for module in CORE if module.count(".") == 1},
}


def planner_imports(path: Path) -> set[str]:
    """The ``planners...`` modules ``path`` imports at run time (not those under ``if TYPE_CHECKING:``)."""
    tree = ast.parse(path.read_text())
    typing_only = {
        id(node)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and getattr(block.test, "id", None) == "TYPE_CHECKING"
        for node in ast.walk(block)
    }
    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("planners"):
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name.startswith("planners"))
    return found


def test_every_planner_module_is_in_a_room():
    free = {"planners/__init__.py", "planners/mechanism", "planners/streams"}  # streams: rounds of the mechanism
    rooms = set(ROOM_IMPORTS) | free
    homeless = [
        str(path.relative_to(ROOT))
        for path in modules("planners")
        if not any(str(path.relative_to(ROOT)).startswith(room) for room in rooms)
    ]
    assert not homeless


@pytest.mark.parametrize("room", sorted(ROOM_IMPORTS))
def test_each_room_imports_only_what_it_may(room):
    paths = [ROOT / room] if room.endswith(".py") else modules(room)
    assert paths
    wrong = {
        str(path.relative_to(ROOT)): sorted(m for m in planner_imports(path) if not m.startswith(ROOM_IMPORTS[room]))
        for path in paths
    }
    assert not {k: v for k, v in wrong.items() if v}
