"""The deterministic Stage-1 initial guess.

Stage 1 is nonconvex: the order in which agents pass the tunnel is the local minimum the
initial guess leads to. The guess is documented and depends on the problem data only:

1. each agent moves along the straight segment from its start to its goal position with the
   rest-to-rest smoothstep profile ``s(tau) = 3 tau^2 - 2 tau^3``, ``tau = k / D_i``, and holds
   the goal for ``k >= D_i``. The duration is as short as the speed bound allows (the peak
   smoothstep speed is ``1.5 d_i / (D_i dt)``, ``d_i`` the largest coordinate distance), plus
   ``GUESS_STAGGER_STEPS`` per rank in the landing order:
   ``D_i = min(L_i, ceil(1.5 d_i / (v_max dt)) + GUESS_STAGGER_STEPS * rank_i)``, rank 0 for the
   earliest landing step (ties by index). The agent landing first therefore passes the
   tunnel first. (Measured on paper-nominal: this needs 2-3x fewer IPOPT iterations than the
   slow profile ``D_i = L_i`` and finds lower-cost local optima.);
2. any guessed position inside an obstacle inflated by ``r + delta`` is pushed radially onto
   the inflated boundary (this moves a path that grazes a wall into the opening);
3. with moving obstacles (aircraft on known trajectories), any guessed position within
   ``2r + delta`` of one at the same step (after the start, before the landing step) is pushed
   radially out of that disc, then out of the walls again: the guess then starts SCP beside the
   traffic instead of through it (measured on a stream round whose straight guess crossed two
   committed aircraft: SCP's elastic steps failed from it and converged from a guess beside them);
4. velocities and controls are the finite differences of the positions, clipped to the bounds.

**A start per passing order** (``order`` given, :mod:`planners.stage1.passing_orders`). The landing-rank
stagger above does not decide who passes the tunnel first when the agents' distances differ (a
short path crosses the middle early whatever its rank), so an ordered start times the crossing
instead. The *bottleneck point* ``b`` is the mean of the obstacle centres (the tunnel's middle;
without obstacles, the mean of all starts and goals). Agent ``i``'s segment comes closest to ``b``
at ``s_i = clip((b - p0_i)'(g_i - p0_i) / ||g_i - p0_i||^2, 0, 1)``, which the smoothstep reaches at
``tau_i = 1/2 - sin(asin(1 - 2 s_i) / 3)``, i.e. at step ``c_i = tau_i D_i``. In the order
``a_0, a_1, ...`` the crossing steps are ``c_{a_0} = tau D_fastest`` and
``c_{a_r} = max(tau_{a_r} D_fastest, c_{a_{r-1}} + ORDER_SPACING_STEPS)``, and
``D_i = min(L_i, ceil(c_i / tau_i))``. Everything else is as above.

**The slowest start** (``slowest=True``): ``D_i = L_i`` for every agent, each reaching its goal at
its landing step. It is the fallback start of a problem with moving obstacles whose candidate
starts all fail in Stage 1 (:func:`planners.mechanism.allocation.allocate`): the traffic that
entered before is mostly ahead and lands first, and a start that takes its time stays behind it
(measured on streams: it rescued the rounds whose fast starts failed, and as the only start it
ended up to 14 % above the fast start's social cost, so it is not the first choice).
"""

from __future__ import annotations

import numpy as np

from planners.geometry.margins import inflation, separation_distance
from planners.geometry.traffic import moving_positions
from planners.problem import Problem

GUESS_STAGGER_STEPS = 3
#: steps between consecutive crossings of the bottleneck in an ordered start (about 2r at v_max)
ORDER_SPACING_STEPS = 3


def smoothstep_positions(start: np.ndarray, goal: np.ndarray, landing_step: int, horizon: int) -> np.ndarray:
    """``(T+1, 2)`` positions ``p_k = start + s(k / L) (goal - start)``, held at the goal after ``L``."""
    tau = np.clip(np.arange(horizon + 1) / landing_step, 0.0, 1.0)
    s = 3 * tau**2 - 2 * tau**3
    return start[None, :] + s[:, None] * (goal - start)[None, :]


def push_out_of_obstacles(positions: np.ndarray, problem: Problem) -> np.ndarray:
    """Project points inside inflated obstacle discs radially onto their boundary."""
    out = positions.copy()
    inflate = inflation(problem)
    for obs in problem.obstacles:
        offset = out - obs.center
        dist = np.linalg.norm(offset, axis=-1)
        limit = obs.radius + inflate
        inside = dist < limit
        safe_dist = np.where(dist > 0, dist, 1.0)
        direction = np.where(dist[:, None] > 0, offset / safe_dist[:, None], np.array([1.0, 0.0]))
        out[inside] = obs.center + direction[inside] * limit
    return out


def push_out_of_moving_obstacles(positions: np.ndarray, problem: Problem, landing_step: int) -> np.ndarray:
    """Project the points of steps ``1 .. landing_step - 1`` that lie within ``2r + delta`` of a moving
    obstacle present at the same step radially onto that disc (in the obstacles' order)."""
    out = positions.copy()
    centres, present = moving_positions(problem)
    limit = separation_distance(problem)
    steps = np.zeros(len(out), dtype=bool)
    steps[1:landing_step] = True
    for centre, here in zip(centres, present, strict=True):
        offset = out - centre
        dist = np.linalg.norm(offset, axis=-1)
        inside = (dist < limit) & here & steps
        direction = np.where(dist[:, None] > 0, offset / np.where(dist > 0, dist, 1.0)[:, None], [1.0, 0.0])
        out[inside] = centre[inside] + direction[inside] * limit
    return out


def _fastest_duration(problem: Problem, i: int) -> int:
    """``ceil(1.5 d_i / (v_max dt))``: the shortest rest-to-rest smoothstep within ``v_max``."""
    agent, dyn = problem.agents[i], problem.dynamics
    dist = float(np.abs(agent.goal[:2] - agent.x0[:2]).max())
    return int(np.ceil(1.5 * dist / (dyn.v_max * dyn.dt)))


def landing_order(problem: Problem) -> tuple[int, ...]:
    """Agents sorted by ``(landing_step, index)``: the order of the documented guess."""
    return tuple(sorted(range(problem.n_agents), key=lambda i: (problem.agents[i].landing_step, i)))


def guess_durations(problem: Problem) -> list[int]:
    """``D_i = min(L_i, ceil(1.5 d_i / (v_max dt)) + GUESS_STAGGER_STEPS * rank_i)``."""
    rank = {agent: r for r, agent in enumerate(landing_order(problem))}
    durations = []
    for i, agent in enumerate(problem.agents):
        fastest = _fastest_duration(problem, i)
        durations.append(max(1, min(agent.landing_step, fastest + GUESS_STAGGER_STEPS * rank[i])))
    return durations


def bottleneck_point(problem: Problem) -> np.ndarray:
    """``b``: the mean obstacle centre, or the mean of all starts and goals without obstacles."""
    if problem.obstacles:
        return np.mean([o.center for o in problem.obstacles], axis=0)
    return np.mean([p for a in problem.agents for p in (a.x0[:2], a.goal[:2])], axis=0)


def crossing_fraction(problem: Problem, i: int, point: np.ndarray) -> float:
    """``tau_i``: the time fraction at which agent ``i``'s smoothstep path is closest to ``point``."""
    agent = problem.agents[i]
    path = agent.goal[:2] - agent.x0[:2]
    length2 = float(path @ path)
    s = 0.0 if length2 == 0.0 else float(np.clip((point - agent.x0[:2]) @ path / length2, 0.0, 1.0))
    return float(0.5 - np.sin(np.arcsin(1.0 - 2.0 * s) / 3.0))  # inverse of s = 3 tau^2 - 2 tau^3


def ordered_durations(problem: Problem, order) -> list[int]:
    """``D_i`` of the start that crosses the bottleneck in ``order`` (see the module docstring)."""
    point = bottleneck_point(problem)
    durations = [0] * problem.n_agents
    previous = -np.inf
    for i in order:
        fastest = _fastest_duration(problem, i)
        tau = crossing_fraction(problem, i, point)
        if tau <= 0.0:  # the path is closest to b at its start: the crossing cannot be timed
            durations[i] = fastest
            continue
        crossing = max(tau * fastest, previous + ORDER_SPACING_STEPS)
        durations[i] = int(np.ceil(crossing / tau - 1e-9))
        previous = tau * durations[i]
    landing = [a.landing_step for a in problem.agents]
    return [max(1, min(d, L)) for d, L in zip(durations, landing, strict=True)]


def initial_guess(problem: Problem, order=None, slowest: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(states (N, T+1, 4), controls (N, T, 2))`` of the documented guess; with ``order`` (a
    permutation of the agents, first to pass first) the start timed to cross in that order. The
    landing order's start *is* the documented guess, so a search over orders that contains the
    landing order never ends above the single guess. ``slowest``: every agent takes until its
    landing step (the module docstring; ``order`` is then ignored)."""
    T, dt, dyn = problem.horizon, problem.dynamics.dt, problem.dynamics
    states = np.zeros((problem.n_agents, T + 1, 4))
    controls = np.zeros((problem.n_agents, T, 2))
    legacy = order is None or tuple(order) == landing_order(problem)
    durations = guess_durations(problem) if legacy else ordered_durations(problem, order)
    if slowest:
        durations = [a.landing_step for a in problem.agents]
    for i, (agent, duration) in enumerate(zip(problem.agents, durations, strict=True)):
        pos = smoothstep_positions(agent.x0[:2], agent.goal[:2], duration, T)
        pos = push_out_of_obstacles(pos, problem)
        pos[0] = agent.x0[:2]
        pos[duration:] = agent.goal[:2]
        if problem.moving_obstacles:
            pos = push_out_of_obstacles(push_out_of_moving_obstacles(pos, problem, agent.landing_step), problem)
        vel = np.zeros_like(pos)
        vel[:-1] = np.diff(pos, axis=0) / dt
        vel[0] = agent.x0[2:]
        vel[duration:] = 0.0
        vel = np.clip(vel, -dyn.v_max, dyn.v_max)
        states[i, :, :2], states[i, :, 2:] = pos, vel
        controls[i] = np.clip(np.diff(vel, axis=0) / dt, -dyn.u_max, dyn.u_max)
        controls[i, duration:] = 0.0
    return states, controls
