"""Problem data: agents, airspace and dynamics as frozen, validated dataclasses.

Every field is checked when the object is built, so a bad scenario fails early with a
:class:`ValidationError` naming the field (``agents[2].goal``) and the reason. Every number has a
finite range (below), checked before any arithmetic on it.

Over 350 lines: the problem's data and all of its validation (ranges, shapes, weights, the pairwise
and memory checks) are one unit; split, each check would import the dataclasses back.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from planners.errors import ValidationError, finite_number

STATE_DIM = 4  # x = [px, py, vx, vy]
CONTROL_DIM = 2  # u = [ax, ay]
#: per-agent weights ``(Q, Qf, R)`` (true or reported), in agent order
Weights = list[tuple[np.ndarray, np.ndarray, np.ndarray]]

# -- the ranges of the numeric fields --------------------------------------------------------------------
# Wide for landing coordination (the paper's case: positions within 60 m, r = 0.3 m, v_max = 10.5 m/s,
# u_max = 22.5 m/s^2, dt = 0.1 s) and far enough from double precision's limits that nothing derived
# from them (squared distances, the cost bound, the reach v_max T dt) can overflow. A number outside
# its range is a ValidationError naming the field, checked before any arithmetic on it.
#: m: the largest ``|x|`` or ``|y|`` of a start, a goal or an obstacle centre, and the largest obstacle radius
POSITION_LIMIT = 1e6
#: m/s: the largest ``v_max`` (and so the largest start speed, which must not exceed ``v_max``)
SPEED_LIMIT = 1e3
#: m/s^2: the largest ``u_max``
ACCELERATION_LIMIT = 1e3
#: s: the smallest and the largest sampling period ``dt``
DT_RANGE = (1e-3, 60.0)
#: m: the largest agent radius ``r`` and separation margin ``delta``
LENGTH_LIMIT = 1e3
#: largest admissible bound on one agent's (true or reported) cost: double precision overflows at
#: 1.8e308, and Stage 1 sums the costs of all agents, so weights (times multipliers) whose cost
#: could exceed this are refused up front instead of turning into inf / NaN inside a solver
COST_LIMIT = 1e290
#: the memory cap of a problem (bytes, 16 GiB: this workplace's machines have 23 GB). A problem whose
#: :func:`memory_estimate` exceeds it is refused when it is built, before any array of its size
#: exists: a scenario file with ``horizon_steps: 1e9`` or thousands of agents gets a field-named
#: error instead of exhausting the machine.
MEMORY_LIMIT = 16 * 2**30


def memory_estimate(n_agents: int, horizon: int) -> float:
    """A conservative estimate (bytes) of the memory the largest solve of one run needs.

    Stage 1 is one sparse NLP over all agents: ``6 N`` variables and ``N (N - 1) / 2`` pairwise rows
    per step, coupled step to step by the dynamics, so a factorization of its KKT system holds about
    one dense block of ``b = 6 N + N (N - 1) / 2`` rows per step: ``8 b^2 (T + 1)`` bytes; times 10
    for the solver's workspace and the cached solvers of the leave-one-out shapes. The nominal case
    (N = 3, T = 220) gives 7.8 MB, N = 10 0.2 GB; the cap (:data:`MEMORY_LIMIT`) is reached at N = 3
    with T of about 490,000 steps, or at T = 220 with 40 agents.
    """
    if max(n_agents, horizon) > 10**15:  # beyond any cap (and beyond float conversion for huge ints)
        return float("inf")
    block = 6.0 * n_agents + n_agents * (n_agents - 1) / 2.0
    return 10.0 * 8.0 * block**2 * (float(horizon) + 1.0)


def _frozen_array(value, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only float copy of ``value`` with the given shape, or a ValidationError."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValidationError(name, f"not numeric ({exc})") from None
    if arr.shape != shape:
        raise ValidationError(name, f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValidationError(name, "contains NaN or infinite entries")
    arr.setflags(write=False)
    return arr


def _check_position(point: np.ndarray, name: str) -> None:
    """``|x|, |y| <= POSITION_LIMIT`` (m) for the position part of ``point``."""
    if np.any(np.abs(point[:2]) > POSITION_LIMIT):
        raise ValidationError(
            name,
            f"position {point[:2].tolist()} outside |x|, |y| <= {POSITION_LIMIT:g} m (planners.problem.POSITION_LIMIT)",
        )


def cost_bound(agent: AgentSpec, dynamics: Dynamics, horizon: int) -> float:
    """An upper bound on ``J_i`` (true weights) over every trajectory within the bounds.

    With componentwise bounds each position error is at most ``|x0 - goal| + v_max T dt`` and each
    velocity error ``2 v_max``, so with ``E`` the largest of them
    ``J <= (T + 1) (16 max(|Q|, |Qf|) E^2 + 4 max|R| u_max^2)`` (``|.|`` the largest entry).
    """
    reach = float(np.abs(agent.goal[:2] - agent.x0[:2]).max()) + dynamics.v_max * horizon * dynamics.dt
    error = max(reach, 2.0 * dynamics.v_max)
    with np.errstate(over="ignore"):
        state = 16.0 * max(float(np.abs(agent.Q).max()), float(np.abs(agent.Qf).max())) * error**2
        control = 4.0 * float(np.abs(agent.R).max()) * dynamics.u_max**2
        return float((horizon + 1) * (state + control))


def _nominal_reference() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    Q = np.diag([22.5, 22.5, 60.0, 60.0])
    matrices = (Q, Q.copy(), np.eye(CONTROL_DIM))
    for m in matrices:
        m.setflags(write=False)
    return matrices


#: the paper's nominal type ``Q = diag(22.5, 22.5, 60, 60)``, ``Qf = Q``, ``R = I``: P6's default
#: public reference for every agent
NOMINAL_REFERENCE = _nominal_reference()


def reference_type(agent: AgentSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Agent ``i``'s public reference ``(Q, Qf, R)`` (:data:`NOMINAL_REFERENCE` unless set)."""
    return agent.reference if agent.reference is not None else NOMINAL_REFERENCE


def _check_psd(matrix: np.ndarray, name: str) -> None:
    if not np.allclose(matrix, matrix.T, rtol=1e-9, atol=1e-12):
        raise ValidationError(name, "must be symmetric")
    eig_min = float(np.linalg.eigvalsh(matrix).min())
    scale = max(1.0, float(np.abs(matrix).max()))
    if eig_min < -1e-9 * scale:
        raise ValidationError(name, f"must be positive semidefinite (smallest eigenvalue {eig_min:.3g})")


@dataclass(frozen=True, eq=False)
class Dynamics:
    """Planar double integrator, exact zero-order hold: ``x+ = A x + B u``.

    ``A = [[I, dt I], [0, I]]``, ``B = [[dt^2/2 I], [dt I]]``; bounds are componentwise:
    ``|vx|, |vy| <= v_max`` and ``|ax|, |ay| <= u_max``.
    """

    dt: float = 0.1
    v_max: float = 10.5
    u_max: float = 22.5

    def __post_init__(self) -> None:
        low, high = DT_RANGE
        object.__setattr__(self, "dt", finite_number(self.dt, "dt", minimum=low, maximum=high))
        for name, limit in (("v_max", SPEED_LIMIT), ("u_max", ACCELERATION_LIMIT)):
            number = finite_number(getattr(self, name), name, minimum=0.0, strict=True, maximum=limit)
            object.__setattr__(self, name, number)

    @property
    def A(self) -> np.ndarray:
        eye, dt = np.eye(2), self.dt
        return np.block([[eye, dt * eye], [np.zeros((2, 2)), eye]])

    @property
    def B(self) -> np.ndarray:
        eye, dt = np.eye(2), self.dt
        return np.vstack([0.5 * dt**2 * eye, dt * eye])


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A static disc ``(c, rho)``; an agent of radius r must keep ``||p - c|| >= rho + r``."""

    center: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _frozen_array(self.center, "obstacle.center", (2,)))
        _check_position(self.center, "obstacle.center")
        radius = finite_number(self.radius, "obstacle.radius", minimum=0.0, strict=True, maximum=POSITION_LIMIT)
        object.__setattr__(self, "radius", radius)


@dataclass(frozen=True, eq=False)
class MovingObstacle:
    """Another aircraft of the problem's radius ``r`` on a known trajectory: a committed aircraft of a
    stream (:mod:`planners.streams`), whose plan no stage of this problem may change.

    ``states (S+1, 4)`` are its states ``c_k = [px, py, vx, vy]`` at the problem's steps
    ``k = 0..S`` (``S >= 1``, at most the horizon). It is in the airspace at those steps and has
    left it after step ``S`` (a landed aircraft leaves at its landing step). Between two samples its
    centre follows the quadratic Bezier curve with control points ``C^0 = c_k``,
    ``C^1 = c_k + dt/2 v_k``, ``C^2 = c_{k+1}`` (exact when the states satisfy the zero-order-hold
    dynamics, as an executed trajectory does). Every stage keeps an agent as far from it as from
    another agent (:mod:`planners.geometry.margins`): ``2r + delta`` in Stage 1, ``2 r_c`` from the
    centre in the corridors (its corridor radius and the agent's), ``2r`` in the safety check; and
    between the samples too when inter-sample safety is on. ``label`` names it in messages.
    """

    states: np.ndarray
    label: str = ""

    def __post_init__(self) -> None:
        try:
            arr = np.array(self.states, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValidationError("states", f"not numeric ({exc})") from None
        if arr.ndim != 2 or arr.shape[1] != STATE_DIM or arr.shape[0] < 2:
            raise ValidationError("states", f"expected shape (S+1, {STATE_DIM}) with S >= 1, got {arr.shape}")
        object.__setattr__(self, "states", _frozen_array(arr, "states", arr.shape))
        if np.any(np.abs(self.states[:, :2]) > POSITION_LIMIT):
            raise ValidationError("states", f"a position outside |x|, |y| <= {POSITION_LIMIT:g} m")
        if np.any(np.abs(self.states[:, 2:]) > SPEED_LIMIT):
            raise ValidationError("states", f"a velocity outside |vx|, |vy| <= {SPEED_LIMIT:g} m/s")
        object.__setattr__(self, "label", str(self.label))

    @property
    def last_step(self) -> int:
        """``S``: the last step at which it is in the airspace."""
        return self.states.shape[0] - 1


@dataclass(frozen=True, eq=False)
class AgentSpec:
    """One aircraft: start ``x0``, goal state, landing step ``L_i`` and true type ``theta_i``.

    ``theta_i = (Q_i, Qf_i, R_i)``; the goal must be a rest state (zero velocity), since the
    agent holds it for every step ``k >= L_i``. ``reference`` is the *public* reference type
    ``(Q, Qf, R)`` the strategyproof variant P6 builds its corridors on (docs/design.md#p6-maximal-in-range);
    ``None`` means the paper's nominal weights (:data:`NOMINAL_REFERENCE`).
    """

    x0: np.ndarray
    goal: np.ndarray
    landing_step: int
    Q: np.ndarray
    Qf: np.ndarray
    R: np.ndarray
    reference: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "x0", _frozen_array(self.x0, "x0", (STATE_DIM,)))
        object.__setattr__(self, "goal", _frozen_array(self.goal, "goal", (STATE_DIM,)))
        object.__setattr__(self, "Q", _frozen_array(self.Q, "Q", (STATE_DIM, STATE_DIM)))
        object.__setattr__(self, "Qf", _frozen_array(self.Qf, "Qf", (STATE_DIM, STATE_DIM)))
        object.__setattr__(self, "R", _frozen_array(self.R, "R", (CONTROL_DIM, CONTROL_DIM)))
        for name in ("x0", "goal"):
            _check_position(getattr(self, name), name)
        if np.any(np.abs(self.x0[2:]) > SPEED_LIMIT):
            raise ValidationError(
                "x0",
                f"start velocity {self.x0[2:].tolist()} outside |vx|, |vy| <= {SPEED_LIMIT:g} m/s "
                "(planners.problem.SPEED_LIMIT)",
            )
        for name in ("Q", "Qf", "R"):
            _check_psd(getattr(self, name), name)
        if self.reference is not None:
            if not isinstance(self.reference, (tuple, list)) or len(self.reference) != 3:
                raise ValidationError("reference", "expected (Q, Qf, R)")
            shapes = ((STATE_DIM, STATE_DIM), (STATE_DIM, STATE_DIM), (CONTROL_DIM, CONTROL_DIM))
            matrices = []
            for name, value, shape in zip(("Q", "Qf", "R"), self.reference, shapes, strict=True):
                matrix = _frozen_array(value, f"reference.{name}", shape)
                _check_psd(matrix, f"reference.{name}")
                matrices.append(matrix)
            object.__setattr__(self, "reference", tuple(matrices))
        step = self.landing_step
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 1:
            raise ValidationError("landing_step", f"must be an integer >= 1, got {step!r}")
        object.__setattr__(self, "landing_step", int(step))
        if np.any(self.goal[2:] != 0.0):
            raise ValidationError("goal", "velocity part must be zero (the agent rests at its goal)")


@dataclass(frozen=True, eq=False)
class Problem:
    """A landing-coordination instance.

    Attributes:
        agents: the aircraft, in index order ``i = 0..N-1``.
        dynamics: shared dynamics and bounds.
        radius: agent disc radius ``r``; pairwise safety is ``||p_i - p_j|| >= 2r``.
        obstacles: static discs (the tunnel walls).
        separation_margin: ``delta``, extra distance Stage 1 keeps so that the nominal
            positions satisfy ``d_ij >= 2r`` strictly after solver tolerance.
        name: a label carried into outcomes.
        horizon_steps: the horizon ``T`` when pinned (``None``: the latest landing step).
        moving_obstacles: aircraft on known trajectories (:class:`MovingObstacle`), kept clear of
            with the pairwise margins; empty for a batch problem.
    """

    agents: tuple[AgentSpec, ...]
    dynamics: Dynamics = field(default_factory=Dynamics)
    radius: float = 0.3
    obstacles: tuple[Obstacle, ...] = ()
    separation_margin: float = 1e-3
    name: str = "custom"
    horizon_steps: int | None = None
    moving_obstacles: tuple[MovingObstacle, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "agents", tuple(self.agents))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "moving_obstacles", tuple(self.moving_obstacles))
        if len(self.agents) < 1:
            raise ValidationError("agents", "at least one agent is required")
        radius = finite_number(self.radius, "radius", minimum=0.0, strict=True, maximum=LENGTH_LIMIT)
        object.__setattr__(self, "radius", radius)
        margin = finite_number(self.separation_margin, "separation_margin", minimum=0.0, maximum=LENGTH_LIMIT)
        object.__setattr__(self, "separation_margin", margin)
        if self.horizon_steps is not None:
            latest = max(getattr(a, "landing_step", 0) for a in self.agents)
            steps = self.horizon_steps
            if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < latest:
                raise ValidationError(
                    "horizon_steps",
                    f"must be an integer >= the latest landing step {latest}, got {self.horizon_steps!r}",
                )
            object.__setattr__(self, "horizon_steps", int(self.horizon_steps))
        for i, agent in enumerate(self.agents):
            if not isinstance(agent, AgentSpec):
                raise ValidationError(f"agents[{i}]", f"must be an AgentSpec, got {type(agent).__name__}")
        self._check_memory()
        for i, agent in enumerate(self.agents):
            self._check_agent(i, agent)
        self._check_pairs()
        self._check_moving()

    # -- validation ---------------------------------------------------------------------------
    def _check_memory(self) -> None:
        """Refuse a horizon or agent count whose solves would exceed :data:`MEMORY_LIMIT` (before any
        per-agent or pairwise check, which would already take long at such sizes)."""
        n, horizon = self.n_agents, self.horizon
        need = memory_estimate(n, horizon)
        if need <= MEMORY_LIMIT:
            return
        cap = f"the cap is {MEMORY_LIMIT / 2**30:g} GiB (planners.problem.MEMORY_LIMIT)"
        horizon = horizon if horizon <= 10**15 else f"{float(min(horizon, 10**300)):.3g}"
        if memory_estimate(n, 1) > MEMORY_LIMIT:  # too many agents at any horizon
            raise ValidationError("agents", f"{n} agents need about {need / 2**30:.3g} GiB at horizon {horizon}; {cap}")
        if self.horizon_steps is not None:
            name = "horizon_steps"
        else:
            latest = max(range(n), key=lambda i: self.agents[i].landing_step)
            name = f"agents[{latest}].landing_step"
        raise ValidationError(
            name, f"a horizon of {horizon} steps with {n} agents needs about {need / 2**30:.3g} GiB; {cap}"
        )

    def _check_agent(self, i: int, agent: AgentSpec) -> None:
        dyn, r, delta = self.dynamics, self.radius, self.separation_margin
        if np.any(np.abs(agent.x0[2:]) > dyn.v_max):
            raise ValidationError(f"agents[{i}].x0", f"start velocity exceeds v_max = {dyn.v_max}")
        bound = cost_bound(agent, dyn, self.horizon)
        if not bound <= COST_LIMIT:
            largest = max(("Q", "Qf", "R"), key=lambda name: float(np.abs(getattr(agent, name)).max()))
            raise ValidationError(
                f"agents[{i}].{largest}",
                f"weights too large: a cost within the bounds can reach {bound:.3g} > {COST_LIMIT:g} "
                "(double precision overflows at 1.8e308)",
            )
        for j, obs in enumerate(self.obstacles):
            for label, point in (("x0", agent.x0[:2]), ("goal", agent.goal[:2])):
                gap = float(np.linalg.norm(point - obs.center)) - obs.radius - r
                if gap < delta:
                    raise ValidationError(
                        f"agents[{i}].{label}",
                        f"position {point.tolist()} is inside obstacles[{j}] inflated by the agent "
                        f"radius (clearance {gap:.3g} m < margin {delta:g} m)",
                    )
        travel = np.abs(agent.goal[:2] - agent.x0[:2])
        reach = dyn.v_max * agent.landing_step * dyn.dt
        if np.any(travel > reach):
            raise ValidationError(
                f"agents[{i}].landing_step",
                f"landing at step {agent.landing_step} ({agent.landing_step * dyn.dt:g} s) needs a "
                f"speed of {travel.max() / (agent.landing_step * dyn.dt):.3g} m/s > v_max = {dyn.v_max}",
            )

    def _check_pairs(self) -> None:
        min_gap = 2 * self.radius + self.separation_margin
        for i in range(self.n_agents):
            for j in range(i + 1, self.n_agents):
                for label in ("x0", "goal"):
                    pi = getattr(self.agents[i], label)[:2]
                    pj = getattr(self.agents[j], label)[:2]
                    dist = float(np.linalg.norm(pi - pj))
                    if dist < min_gap:
                        raise ValidationError(
                            f"agents[{i}].{label}",
                            f"overlaps agents[{j}].{label}: distance {dist:.3g} m < "
                            f"2*radius + separation_margin = {min_gap:.3g} m",
                        )

    def _check_moving(self) -> None:
        """Each moving obstacle within the horizon, and no agent pinned (at its start, step 0, or at
        its goal, steps ``>= L_i``) within ``2r + delta`` of one."""
        min_gap = 2 * self.radius + self.separation_margin
        for j, moving in enumerate(self.moving_obstacles):
            if not isinstance(moving, MovingObstacle):
                raise ValidationError(
                    f"moving_obstacles[{j}]", f"must be a MovingObstacle, got {type(moving).__name__}"
                )
            if moving.last_step > self.horizon:
                raise ValidationError(
                    f"moving_obstacles[{j}].states",
                    f"{moving.last_step + 1} states reach beyond the horizon T = {self.horizon} (at most T + 1)",
                )
            positions = moving.states[:, :2]
            for i, agent in enumerate(self.agents):
                start = float(np.linalg.norm(agent.x0[:2] - positions[0]))
                if start < min_gap:
                    raise ValidationError(
                        f"agents[{i}].x0",
                        f"within {start:.3g} m of moving_obstacles[{j}] at step 0 "
                        f"(2*radius + separation_margin = {min_gap:.3g} m)",
                    )
                held = positions[agent.landing_step :]
                if len(held):
                    gap = np.linalg.norm(held - agent.goal[:2], axis=-1)
                    k = int(np.argmin(gap))
                    if gap[k] < min_gap:
                        raise ValidationError(
                            f"agents[{i}].goal",
                            f"moving_obstacles[{j}] comes within {gap[k]:.3g} m of it at step "
                            f"{agent.landing_step + k}, after the landing step {agent.landing_step} "
                            f"(2*radius + separation_margin = {min_gap:.3g} m)",
                        )

    # -- derived quantities -------------------------------------------------------------------
    @property
    def n_agents(self) -> int:
        return len(self.agents)

    @property
    def horizon(self) -> int:
        """Common horizon ``T = max_i L_i`` (or the pinned ``horizon_steps``)."""
        latest = max(a.landing_step for a in self.agents)
        return latest if self.horizon_steps is None else self.horizon_steps

    def without(self, i: int) -> Problem:
        """The leave-one-out problem with agent ``i`` removed.

        The horizon stays the full problem's ``T`` (docs/design.md#notation-and-signs): the removed agent may
        have been the one landing last.
        """
        return replace(
            self,
            agents=tuple(a for j, a in enumerate(self.agents) if j != i),
            name=f"{self.name}-without-{i}",
            horizon_steps=self.horizon,
        )


def as_report_multipliers(multipliers, n_agents: int) -> np.ndarray:
    """Validate report multipliers: shape ``(N,)`` (scalar report ``lambda_i``) or ``(N, 2)``
    (per-term report ``(lambda_Q, lambda_R)``; ``lambda_Q`` scales ``Q`` and ``Qf``).

    Returns an ``(N, 2)`` array of ``(lambda_Q, lambda_R)``.
    """
    try:
        lam = np.array(multipliers, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError("multipliers", f"not numeric ({exc})") from None
    if lam.ndim == 1:
        if lam.shape[0] != n_agents:
            raise ValidationError("multipliers", f"expected {n_agents} values (one per agent), got {lam.shape[0]}")
        lam = np.repeat(lam[:, None], 2, axis=1)
    elif lam.shape != (n_agents, 2):
        raise ValidationError("multipliers", f"expected shape ({n_agents},) or ({n_agents}, 2), got {lam.shape}")
    if not np.all(np.isfinite(lam)):
        raise ValidationError("multipliers", "contains NaN or infinite values")
    if np.any(lam <= 0):
        bad = np.flatnonzero(np.any(lam <= 0, axis=1))
        values = ", ".join(
            f"agent {i}: {lam[i, 0]:g}" if lam[i, 0] == lam[i, 1] else f"agent {i}: ({lam[i, 0]:g}, {lam[i, 1]:g})"
            for i in bad
        )
        raise ValidationError("multipliers", f"must be positive, got {values} (0-based)")
    return lam


def reported_weights(agent: AgentSpec, multiplier: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``theta~_i = (lambda_Q Q, lambda_Q Qf, lambda_R R)``."""
    lam_q, lam_r = float(multiplier[0]), float(multiplier[1])
    return lam_q * agent.Q, lam_q * agent.Qf, lam_r * agent.R
