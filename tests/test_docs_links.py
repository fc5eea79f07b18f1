"""The documentation points only at things the repository has.

- Every relative link of README.md, CHANGELOG.md and docs/ (``[text](target)`` and images) names a
  file or folder that exists, and its ``#anchor``, if any, is a heading of the target page (GitHub's
  slugs, which ``mkdocs.yml`` uses too).
- Every repository path the same pages name in backticks (``planners/stage1/scp.py``,
  ``tests/planners/test_fast_paths.py``, ``benchmarks/results/...``) exists.
- Nothing in the repository's text (code, tests, docs) refers to a document or tracker outside it:
  no outside design file, no sibling ``shared`` folder, no tracker issue numbers. The recorded
  measurement data under ``benchmarks/results/`` (where a run's code lived) is data, not a
  reference, and is left out.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]
#: the top-level entries a path in backticks may start with
TOP = ("planners/", "aam_vcg_env/", "agents/", "examples/", "benchmarks/", "docs/", "tests/", ".ci/")
TOP_FILES = ("README.md", "CHANGELOG.md", "pyproject.toml", "constraints.txt", "mkdocs.yml", ".gitignore")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
CODE_SPAN = re.compile(r"`([^`\n]+)`")


def page_text(page: Path) -> str:
    """The page without its fenced code blocks (their contents are code, not links)."""
    return re.sub(r"```.*?```", "", page.read_text(), flags=re.S)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, each space a hyphen."""
    text = re.sub(r"`|\*\*|\*", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for line in page_text(page).splitlines():
        match = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", line)
        if not match:
            continue
        base = slug(match.group(2))
        count = seen.get(base, 0)
        seen[base] = count + 1
        out.add(base if count == 0 else f"{base}-{count}")
    return out


def links() -> list[tuple[Path, str]]:
    found = []
    for page in PAGES:
        for target in LINK.findall(page_text(page)):
            if not re.match(r"^[a-z]+:", target):  # http(s), mailto: not a repository link
                found.append((page, target))
    return found


def test_the_pages_have_links_to_check():
    assert len(PAGES) >= 10 and len(links()) >= 40


@pytest.mark.parametrize("page, target", links(), ids=lambda v: v if isinstance(v, str) else v.name)
def test_relative_link_resolves(page: Path, target: str):
    path, _, anchor = target.partition("#")
    resolved = (page.parent / path).resolve() if path else page
    assert resolved.exists(), f"{page.relative_to(ROOT)}: {target} does not exist"
    assert ROOT in resolved.parents or resolved == ROOT, f"{page.relative_to(ROOT)}: {target} leaves the repository"
    if anchor:
        assert resolved.suffix == ".md", f"{target}: an anchor into a file that is not a page"
        assert anchor in anchors(resolved), f"{page.relative_to(ROOT)}: no heading #{anchor} in {path or page.name}"


def named_paths() -> list[tuple[Path, str]]:
    found = []
    for page in PAGES:
        for span in CODE_SPAN.findall(page_text(page)):
            token = span.split("::", 1)[0].split()[0] if span.split() else ""
            if token.startswith(TOP) or token in TOP_FILES:
                if re.match(r"^aam_vcg_env/[A-Z]\w*-v\d+$", token):  # an environment id, not a path
                    continue
                if not re.search(r"[<>*{}]|\.\.\.|…", token):  # a pattern, not a path
                    found.append((page, token.rstrip(".,;:")))
    return found


def test_the_pages_name_paths_to_check():
    assert len(named_paths()) >= 40


@pytest.mark.parametrize("page, path", named_paths(), ids=lambda v: v if isinstance(v, str) else v.name)
def test_named_repository_path_exists(page: Path, path: str):
    assert (ROOT / path).exists(), f"{page.relative_to(ROOT)} names {path}, which the repository does not have"


def tracked_text_files() -> list[Path]:
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    suffixes = {".py", ".md", ".toml", ".txt", ".yml", ".yaml", ".cfg", ""}
    return [
        ROOT / n
        for n in names.splitlines()
        if Path(n).suffix in suffixes and not n.startswith("benchmarks/results/") and (ROOT / n).is_file()
    ]


#: built from pieces so that this file does not match itself
OUTSIDE = [
    re.compile("DES" + r"IGN(\.md| section)"),
    re.compile(r"\.\./" + "shared"),
    re.compile(r"\b[Ii]ssues? " + r"#?\d+"),
    re.compile(r"\b[Ii]ssue" + r"'s\b"),
]


def test_nothing_points_outside_the_repository():
    files = tracked_text_files()
    assert len(files) > 100
    offending = []
    for path in files:
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if any(p.search(line) for p in OUTSIDE):
                offending.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert not offending, "\n".join(offending)
