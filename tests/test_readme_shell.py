"""The README's shell commands run as written, in a fresh shell after the Quick start.

Every line of every ``bash`` block of README.md is one command, and each is exactly one of:

- **run** here: in a fresh ``bash`` that first does what the Quick start says
  (``source .venv/bin/activate``: the virtual environment this suite runs in), in a scratch
  directory that holds the repository's files (so ``results/`` and ``out.json`` land there), and
  must exit 0;
- **parsed** only, for the training runs that take minutes (the examples' own argument parsers
  must accept the README's flags, so a renamed or removed flag fails here); the examples
  themselves run in ``tests/agents/``;
- **left out** with a reason: the Quick start's installs and the suite itself (CI runs them), the
  site build (``tests/test_docs_site.py`` runs it), the activation (every command here starts with it).

A new command that is none of these fails ``test_every_command_is_classified``.
"""

from __future__ import annotations

import importlib.util
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
ACTIVATE = Path(sys.prefix) / "bin" / "activate"

#: commands not run here, and why (matched by their start)
LEFT_OUT = {
    "python3 -m venv .venv": "the Quick start's install and main job, and CI's own command (.ci/run)",
    'pip install -e ".[rl]"': "an install; the test extra this suite runs in has the rl stack already",
    "source .venv/bin/activate": "every command here runs after it",
    "python -m pytest": "the suite itself",
    "mkdocs build --strict": "tests/test_docs_site.py builds the site with --strict",
}
#: training runs of minutes: their flags are parsed by the example's own parser
PARSED = ("python examples/marl_ppo.py", "python examples/torchrl_mappo.py")
#: read-only commands that look at the repository itself
IN_ROOT = ("ruff check",)


def blocks() -> list[list[str]]:
    found = re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)
    return [[line.strip() for line in block.splitlines() if line.strip()] for block in found]


def commands() -> list[str]:
    return [command for block in blocks() for command in block]


def runnable_blocks() -> list[list[str]]:
    """Each block's commands to run, in order (a block is what a user types in one go)."""
    return [run for run in ([c for c in block if kind(c) == "run"] for block in blocks()) if run]


def kind(command: str) -> str:
    if any(command.startswith(prefix) for prefix in LEFT_OUT):
        return "left out"
    if command.startswith(PARSED):
        return "parsed"
    return "run"


def test_every_command_is_classified():
    listed = commands()
    assert len(listed) >= 12
    assert sum(kind(c) == "run" for c in listed) >= 8, "most of the README's commands must really run"
    # each exception is still in the README (a stale exception would hide nothing, but says something false)
    for prefix in [*LEFT_OUT, *PARSED]:
        assert any(c.startswith(prefix) for c in listed), f"{prefix!r} is listed here but not in the README"


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("readme-shell")
    for entry in ROOT.iterdir():
        if entry.name not in {".venv", ".git", "results", "site"}:
            (work / entry.name).symlink_to(entry)
    return work


@pytest.mark.parametrize("block", runnable_blocks(), ids=lambda block: block[0][:60])
def test_commands_run_as_written(block: list[str], scratch: Path):
    """One fresh shell per block, its commands in order, each one's exit status checked."""
    if not ACTIVATE.is_file():
        pytest.skip(f"the suite does not run in a virtual environment ({sys.prefix})")
    cwd = ROOT if all(c.startswith(IN_ROOT) for c in block) else scratch
    script = "\n".join(["set -eo pipefail", f"source {shlex.quote(str(ACTIVATE))}", *block])
    result = subprocess.run(["bash", "-c", script], cwd=cwd, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, f"{block}\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"


@pytest.mark.parametrize("command", [c for c in commands() if kind(c) == "parsed"])
def test_training_command_flags_parse(command: str):
    argv = shlex.split(command)
    script = ROOT / argv[1]
    spec = importlib.util.spec_from_file_location(f"readme_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    try:
        spec.loader.exec_module(module)
        module.parse_args(argv[2:])
    except SystemExit as exc:  # argparse's error: a flag the script does not take
        pytest.fail(f"{command}: the example rejects its README flags ({exc})")
    finally:
        sys.modules.pop(spec.name, None)
