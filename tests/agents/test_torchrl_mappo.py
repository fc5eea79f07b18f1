"""``examples/torchrl_mappo.py``: TorchRL's multi-agent PPO on the report game, run as a user runs it.

The slow tests run the script in a fresh interpreter on ``compact-3`` with the paper's sampled-only
safety (they pin incentives, not safety, as the other learning tests do) and read what it wrote:
under P1 every agent learns to overstate; under P6 the learned profile's NashConv, recomputed here
with :func:`aam_vcg_env.studies.exploitability.nash_conv`, is at solver tolerance. Step counts were
measured to learn within the suite's budget (about 17 s and 11 s on an idle core).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import aam_vcg_env
import planners
from aam_vcg_env.studies.exploitability import nash_conv

SCRIPT = Path(__file__).resolve().parents[2] / "examples" / "torchrl_mappo.py"
#: NashConv "at solver tolerance", relative to sum |u_i|. P6's utility is flat in the report up to the QP
#: tolerance and the tie-break, which moves each joint QP's optimum by at most 2.5e-7 of the reported social
#: cost (docs/strategyproof.md); a gain compares two runs of an allocation and a pivot each, so three agents'
#: gains add up to about 3e-6. A real incentive is far above: P1's truthful profile has 2.4e-3 on compact-3,
#: and a P6 profile that a too-fast learner drove to lambda = 0.0175 had 8.6e-4.
TOLERANCE = 1e-5


def run_example(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / "out"
    command = [sys.executable, str(SCRIPT), "--sampled-safety", "--seed", "0", "--out", str(out), *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=SCRIPT.parents[1])
    assert done.returncode == 0, done.stderr[-3000:]
    assert "learned lambda" in done.stdout and done.stderr.strip() == "", done.stderr[-3000:]
    for name in ("profile.json", "policy.pt", "curve.csv"):
        assert (out / name).is_file(), name
    assert list((out / "tensorboard").rglob("events.out.tfevents.*")), "no TensorBoard log"
    return json.loads((out / "profile.json").read_text())


@pytest.mark.slow
def test_p1_every_agent_learns_to_overstate(tmp_path):
    """Measured at 360 agent steps (3 batches): 6.35, 5.93, 5.80 from 1.46, 1.28, 1.24 before training."""
    profile = run_example(tmp_path, "--variant", "P1", "--steps", "360", "--no-nashconv")
    learned, initial = np.array(profile["multipliers"]), np.array(profile["initial_multipliers"])
    assert profile["agent_steps"] == 360 and profile["mode"] == "mappo" and learned.shape == (3,)
    assert learned.mean() > 1 and np.all(learned > 1), learned
    # it learned: the reports climbed by more than a factor 1.8 from where the untrained policy stood
    assert np.log10(learned).mean() > np.log10(initial).mean() + 0.25, (initial, learned)


@pytest.mark.slow
def test_p6_learned_profile_is_an_equilibrium_to_solver_tolerance(tmp_path):
    """Measured at 240 agent steps: reports 1.56, 1.49, 1.48, NashConv 0.548 (2.9e-6 of sum |u_i|)."""
    args = ("--variant", "P6", "--steps", "240", "--grid-size", "5", "--refine-evals", "4")
    profile = run_example(tmp_path, *args)
    assert 0 <= profile["nash_conv_rel_learned"] <= TOLERANCE, profile
    # the profile the script saved, searched again here with the project's exploitability code
    env = aam_vcg_env.parallel_env(
        scenario="compact",
        n_agents=3,
        variant="P6",
        reward_mode="scaled",
        mechanism_options=profile["mechanism_options"],
    )
    env.reset(seed=0)
    result = nash_conv(env, profile["multipliers"], grid_size=5, max_refine_evals=4)
    assert result.nash_conv == pytest.approx(profile["nash_conv_learned"], rel=1e-9, abs=1e-9)
    assert result.nash_conv_rel <= TOLERANCE


def load_example():
    spec = importlib.util.spec_from_file_location("torchrl_mappo_example", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    ("field", "value"),
    [("steps", 0), ("agents", True), ("lr", -1.0), ("minibatch", 41), ("variant", "P9"), ("entropy_coeff", np.nan)],
)
def test_settings_are_validated_naming_the_field(field, value):
    example = load_example()
    with pytest.raises(planners.ValidationError) as excinfo:
        example.Settings(**{field: value})
    assert excinfo.value.field == field


def test_command_line_errors_name_the_flag(capsys):
    example = load_example()
    with pytest.raises(SystemExit):
        example.parse_args(["--minibatch", "50", "--frames-per-batch", "40"])
    assert "--minibatch" in capsys.readouterr().err
    settings, args = example.parse_args(["--variant", "P6", "--ippo", "--steps", "100"])
    assert (settings.variant, settings.mappo, settings.iterations, settings.agent_steps) == ("P6", False, 1, 120)
