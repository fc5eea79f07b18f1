"""Scenarios: the paper's nominal case, its Monte Carlo sampler, an N-agent scaling family, files.

``get(name, **kw)`` builds a :class:`planners.Problem` by name; ``sample(rng, ...)`` draws one
Monte Carlo scenario; ``load(path)`` / ``save(problem, path)`` read and write scenario files
(JSON, or YAML by extension) with the fields of the outcome JSON's ``scenario`` block.

Numbers the paper gives are used exactly; the rest are documented assumptions:

- ``Qf = Q`` (the paper does not give a terminal weight);
- the tunnel: two disc walls of radius 5 m centred at ``(0, +5.5)`` and ``(0, -5.5)``, an
  opening of half-width 0.5 m at ``x = 0`` (so agents of radius 0.3 m pass single file);
- ``paper-scaling(N)``: starts at ``x = 40`` with ``y`` spaced 2 m apart and centred on 0,
  goals at ``x = -40`` with the ``y`` order reversed, landing steps ``180 + 20 (N - 1 - i)``;
  for ``N = 3`` this is exactly ``paper-nominal``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from planners import AgentSpec, Dynamics, Obstacle, Problem, ValidationError
from planners.serialization import problem_from_dict, problem_to_dict

NOMINAL_Q = np.diag([22.5, 22.5, 60.0, 60.0])
NOMINAL_R = np.eye(2)
TUNNEL = (Obstacle(center=(0.0, 5.5), radius=5.0), Obstacle(center=(0.0, -5.5), radius=5.0))
PAPER_DYNAMICS = Dynamics(dt=0.1, v_max=10.5, u_max=22.5)
PAPER_RADIUS = 0.3
NOMINAL_MISREPORTER = 2  # agent 3 in the paper's numbering
NOMINAL_MISREPORT = 100.0

#: the paper's Monte Carlo ranges (DESIGN section 4)
MONTECARLO_RANGES = {
    "start_x": (30.0, 50.0),
    "goal_x": (-50.0, -30.0),
    "y": (-4.0, 4.0),
    "start_velocity": (-0.5, 0.5),
    "cost_scale": (1.0, 50.0),
}


def landing_steps(n_agents: int) -> list[int]:
    """``L_i = 180 + 20 (N - 1 - i)``: 220, 200, 180 for the nominal three agents."""
    return [180 + 20 * (n_agents - 1 - i) for i in range(n_agents)]


def paper_scaling(n_agents: int = 3) -> Problem:
    """The N-agent family of the scalability study (reduces to ``paper-nominal`` at N = 3)."""
    if not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
        raise ValidationError("n_agents", f"must be an integer >= 1, got {n_agents!r}")
    ys = 2.0 * ((n_agents - 1) / 2 - np.arange(n_agents))
    agents = tuple(
        AgentSpec(
            x0=[40.0, ys[i], 0.0, 0.0],
            goal=[-40.0, -ys[i], 0.0, 0.0],
            landing_step=step,
            Q=NOMINAL_Q,
            Qf=NOMINAL_Q,
            R=NOMINAL_R,
        )
        for i, step in enumerate(landing_steps(n_agents))
    )
    name = "paper-nominal" if n_agents == 3 else f"paper-scaling-{n_agents}"
    return Problem(agents=agents, dynamics=PAPER_DYNAMICS, radius=PAPER_RADIUS, obstacles=TUNNEL, name=name)


def paper_nominal() -> Problem:
    """The paper's nominal three-agent landing case."""
    return paper_scaling(3)


def nominal_multipliers(n_agents: int = 3) -> list[float]:
    """The paper's nominal report profile: agent 3 (index 2) misreports by 100."""
    lam = [1.0] * n_agents
    lam[min(NOMINAL_MISREPORTER, n_agents - 1)] = NOMINAL_MISREPORT
    return lam


def sample(rng: np.random.Generator, n_agents: int = 3, max_tries: int = 1000) -> Problem:
    """One draw of the paper's Monte Carlo sampler (DESIGN section 4).

    Start ``x ~ U[30, 50]``, goal ``x ~ U[-50, -30]``, start and goal ``y ~ U[-4, 4]``, start
    velocity components ``~ U[-0.5, 0.5]``, a per-agent true cost scale ``~ U[1, 50]`` applied
    to ``Q, Qf, R``; landing steps as :func:`landing_steps`. Invalid draws (overlapping
    starts or goals, inside a wall) are rejected and redrawn; the draw order is fixed, so a
    seed gives one scenario.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValidationError("rng", f"expected a numpy Generator, got {type(rng).__name__}")
    rg = MONTECARLO_RANGES
    steps = landing_steps(n_agents)
    for _ in range(max_tries):
        start_x = rng.uniform(*rg["start_x"], n_agents)
        goal_x = rng.uniform(*rg["goal_x"], n_agents)
        start_y = rng.uniform(*rg["y"], n_agents)
        goal_y = rng.uniform(*rg["y"], n_agents)
        start_v = rng.uniform(*rg["start_velocity"], (n_agents, 2))
        scale = rng.uniform(*rg["cost_scale"], n_agents)
        try:
            agents = tuple(
                AgentSpec(
                    x0=[start_x[i], start_y[i], *start_v[i]],
                    goal=[goal_x[i], goal_y[i], 0.0, 0.0],
                    landing_step=steps[i],
                    Q=scale[i] * NOMINAL_Q,
                    Qf=scale[i] * NOMINAL_Q,
                    R=scale[i] * NOMINAL_R,
                )
                for i in range(n_agents)
            )
            return Problem(
                agents=agents, dynamics=PAPER_DYNAMICS, radius=PAPER_RADIUS, obstacles=TUNNEL, name="paper-montecarlo"
            )
        except ValidationError:
            continue
    raise RuntimeError(f"no valid Monte Carlo draw in {max_tries} tries")


def sample_misreporter(rng: np.random.Generator, n_agents: int = 3) -> int:
    """The Monte Carlo protocol's misreporting agent (uniform over agents)."""
    return int(rng.integers(n_agents))


def compact(n_agents: int = 2) -> Problem:
    """A small, fast scenario for tests and quick experiments (not from the paper).

    A 12 m approach through a tunnel of two 2 m disc walls at ``(0, +-2.5)`` (opening half
    width 0.5 m), starts at ``x = 6`` and goals at ``x = -6`` with ``y`` spaced 1.2 m apart and
    reversed, landing steps ``30 + 5 (N - 1 - i)``, nominal weights. A full P4 run of the
    two-agent case takes a fraction of a second.
    """
    if not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
        raise ValidationError("n_agents", f"must be an integer >= 1, got {n_agents!r}")
    ys = 1.2 * ((n_agents - 1) / 2 - np.arange(n_agents))
    agents = tuple(
        AgentSpec(
            x0=[6.0, ys[i], 0.0, 0.0],
            goal=[-6.0, -ys[i], 0.0, 0.0],
            landing_step=30 + 5 * (n_agents - 1 - i),
            Q=NOMINAL_Q,
            Qf=NOMINAL_Q,
            R=NOMINAL_R,
        )
        for i in range(n_agents)
    )
    walls = (Obstacle(center=(0.0, 2.5), radius=2.0), Obstacle(center=(0.0, -2.5), radius=2.0))
    return Problem(
        agents=agents, dynamics=PAPER_DYNAMICS, radius=PAPER_RADIUS, obstacles=walls, name=f"compact-{n_agents}"
    )


def _montecarlo(seed: int = 0, n_agents: int = 3) -> Problem:
    return sample(np.random.default_rng(seed), n_agents=n_agents)


SCENARIOS: dict[str, Callable[..., Problem]] = {
    "paper-nominal": paper_nominal,
    "paper-montecarlo": _montecarlo,
    "paper-scaling": paper_scaling,
    "compact": compact,
}


def names() -> tuple[str, ...]:
    return tuple(SCENARIOS)


def get(name: str, **kwargs) -> Problem:
    """A scenario by name: ``paper-nominal``; ``paper-montecarlo`` (``seed``, ``n_agents``);
    ``paper-scaling`` (``n_agents``), also written ``paper-scaling-5``; or a scenario file path.
    """
    if name in SCENARIOS:
        return SCENARIOS[name](**kwargs)
    if name.startswith("paper-scaling-") and name.rsplit("-", 1)[1].isdigit():
        return paper_scaling(int(name.rsplit("-", 1)[1]), **kwargs)
    path = Path(name)
    if path.suffix.lower() in (".json", ".yaml", ".yml"):
        return load(path)
    raise ValidationError(
        "scenario", f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)}, or a .json/.yaml file)"
    )


def load(path: str | Path) -> Problem:
    """Read a scenario file (JSON or YAML); an outcome JSON also works (its ``scenario`` block)."""
    path = Path(path)
    if not path.is_file():
        raise ValidationError("scenario", f"file not found: {path}")
    text = path.read_text()
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(text)
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValidationError("scenario", f"{path} is not valid JSON ({exc})") from None
    if isinstance(data, dict) and isinstance(data.get("scenario"), dict):
        data = data["scenario"]  # an outcome JSON: its scenario block
    return problem_from_dict(data)


def save(problem: Problem, path: str | Path) -> Path:
    """Write ``problem`` as JSON or YAML (by extension)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = problem_to_dict(problem)
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        path.write_text(yaml.safe_dump(data, sort_keys=False))
    else:
        path.write_text(json.dumps(data, indent=1))
    return path
