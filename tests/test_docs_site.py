"""The API reference site builds from the docstrings with every warning an error.

``mkdocs build --strict`` (mkdocs.yml: mkdocs-material and mkdocstrings' Python handler) fails on a
docstring griffe cannot parse (a parameter without a type where it needs one, a broken section), a
link between pages to a missing page or heading, or a page left out of the navigation. The built
page must document the public surface docs/design.md names.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs")
pytest.importorskip("mkdocstrings_handlers.python")

ROOT = Path(__file__).resolve().parents[1]
#: objects the API page must document (anchors mkdocstrings gives them)
REQUIRED = (
    "planners.run", "planners.Outcome", "planners.Outcome.social_valuation", "planners.Outcome.transfer",
    "planners.MechanismOptions", "planners.Problem", "planners.AgentSpec", "planners.scenarios.get",
    "planners.scenarios.sample", "aam_vcg_env.parallel_env", "aam_vcg_env.default_config",
    "aam_vcg_env.SingleReportEnv", "aam_vcg_env.studies.sweep.run_sweep",
    "aam_vcg_env.studies.montecarlo.run_montecarlo", "aam_vcg_env.studies.probe.run_probe",
)  # fmt: skip


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT, capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-4000:]
    return out


def test_the_site_builds_strictly_and_has_every_page(site):
    for page in ("index.html", "api/index.html", "design/index.html", "history/performance-log/index.html"):
        assert (site / page).is_file(), page


def test_the_api_page_documents_the_public_surface(site):
    html = (site / "api" / "index.html").read_text()
    missing = [name for name in REQUIRED if f'id="{name}"' not in html]
    assert not missing, missing
