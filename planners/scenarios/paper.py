"""The paper's scenarios: the nominal case, its Monte Carlo sampler and the N-agent scaling family.

Numbers the paper gives are used exactly; the rest are documented assumptions:

- ``Qf = Q`` (the paper does not give a terminal weight);
- the tunnel: two disc walls of radius 5 m centred at ``(0, +5.5)`` and ``(0, -5.5)``, an
  opening of half-width 0.5 m at ``x = 0`` (so agents of radius 0.3 m pass single file);
- ``paper-scaling(N)``: starts at ``x = 40`` with ``y`` spaced 2 m apart and centred on 0,
  goals at ``x = -40`` with the ``y`` order reversed, landing steps ``180 + 20 (N - 1 - i)``;
  for ``N = 3`` this is exactly ``paper-nominal``.
"""

from __future__ import annotations

import numpy as np

from planners.errors import ValidationError
from planners.problem import AgentSpec, Dynamics, Obstacle, Problem

NOMINAL_Q = np.diag([22.5, 22.5, 60.0, 60.0])
NOMINAL_R = np.eye(2)
TUNNEL = (Obstacle(center=(0.0, 5.5), radius=5.0), Obstacle(center=(0.0, -5.5), radius=5.0))
PAPER_DYNAMICS = Dynamics(dt=0.1, v_max=10.5, u_max=22.5)
PAPER_RADIUS = 0.3
NOMINAL_MISREPORTER = 2  # agent 3 in the paper's numbering
NOMINAL_MISREPORT = 100.0

#: the paper's Monte Carlo ranges (docs/design.md#scenarios)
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
    check_agent_count(n_agents)
    name = "paper-nominal" if n_agents == 3 else f"paper-scaling-{n_agents}"
    return column_problem(n_agents, 2.0, 40.0, -40.0, landing_steps(n_agents), TUNNEL, name)


def check_agent_count(n_agents) -> None:
    if not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
        raise ValidationError("n_agents", f"must be an integer >= 1, got {n_agents!r}")


def column_problem(
    n_agents: int, spacing: float, x_start: float, x_goal: float, steps, obstacles, name: str
) -> Problem:
    """``n_agents`` at rest in a column ``spacing`` m apart (centred on ``y = 0``) at ``x = x_start``,
    landing at ``x = x_goal`` with the ``y`` order reversed at ``steps``; nominal weights, paper dynamics."""
    ys = spacing * ((n_agents - 1) / 2 - np.arange(n_agents))
    agents = tuple(
        AgentSpec(
            x0=[x_start, ys[i], 0.0, 0.0],
            goal=[x_goal, -ys[i], 0.0, 0.0],
            landing_step=step,
            Q=NOMINAL_Q,
            Qf=NOMINAL_Q,
            R=NOMINAL_R,
        )
        for i, step in enumerate(steps)
    )
    return Problem(agents=agents, dynamics=PAPER_DYNAMICS, radius=PAPER_RADIUS, obstacles=obstacles, name=name)


def paper_nominal() -> Problem:
    """The paper's nominal three-agent landing case."""
    return paper_scaling(3)


def nominal_multipliers(n_agents: int = 3) -> list[float]:
    """The paper's nominal report profile: agent 3 (index 2) misreports by 100."""
    lam = [1.0] * n_agents
    lam[min(NOMINAL_MISREPORTER, n_agents - 1)] = NOMINAL_MISREPORT
    return lam


def sample(rng: np.random.Generator, n_agents: int = 3, max_tries: int = 1000) -> Problem:
    """One draw of the paper's Monte Carlo sampler (docs/design.md#scenarios).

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


def check_seed(seed) -> int:
    """A scenario seed, an integer >= 0 (a ValidationError naming ``seed`` otherwise, where numpy's
    own error names no field)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValidationError("seed", f"must be an integer >= 0, got {seed!r}")
    return int(seed)


def seeded_rng(seed) -> np.random.Generator:
    """``default_rng(seed)`` for a scenario seed (:func:`check_seed`)."""
    return np.random.default_rng(check_seed(seed))


def montecarlo_case(seed: int, n_agents: int = 3) -> tuple[Problem, int]:
    """The Monte Carlo protocol for ``seed``: ``rng = default_rng(seed)``, then the scenario
    (:func:`sample`), then the misreporter (:func:`sample_misreporter`) from the same generator."""
    rng = seeded_rng(seed)
    problem = sample(rng, n_agents=n_agents)
    return problem, sample_misreporter(rng, n_agents)
