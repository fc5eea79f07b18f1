"""``constraints.txt`` pins, to one version each, every dependency pyproject.toml declares (runtime and
extras), within pyproject's own range, and the solver and numpy versions the reference outcomes
were made with, so ``pip install -e . -c constraints.txt`` reproduces the README's numbers' set-up."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def pyproject_requirements() -> dict[str, list[Requirement]]:
    """``{"runtime": [...], "<extra>": [...]}`` from pyproject.toml."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    groups = {"runtime": project["dependencies"], **project["optional-dependencies"]}
    return {group: [Requirement(r) for r in reqs] for group, reqs in groups.items()}


def pins() -> dict[str, Version]:
    """The ``name==version`` lines of constraints.txt (every line that is not a comment is one)."""
    out = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        requirement = Requirement(line)
        (specifier,) = requirement.specifier  # exactly one: a pin
        assert specifier.operator == "==", line
        name = canonicalize_name(requirement.name)
        assert name not in out, f"{name} pinned twice"
        out[name] = Version(specifier.version)
    return out


def test_every_dependency_of_pyproject_is_pinned_within_its_range():
    pinned = pins()
    for group, requirements in pyproject_requirements().items():
        for requirement in requirements:
            name = canonicalize_name(requirement.name)
            if name == "aam-vcg-env":  # an extra of this package (dev = test + rl)
                continue
            assert name in pinned, f"{requirement} ({group}) is not pinned in constraints.txt"
            assert requirement.specifier.contains(pinned[name], prereleases=True), (str(requirement), pinned[name])


def test_the_pins_are_the_versions_the_references_were_made_with():
    pinned = pins()
    made_with = json.loads((ROOT / "tests" / "data" / "references" / "nominal-P4.json").read_text())["made_with"]
    for name in ("numpy", "scipy", "casadi", "piqp"):
        assert pinned[name] == Version(made_with[name]), name
    assert made_with["python"].startswith("3.11"), "constraints.txt says which Python it was made with"
