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
3. velocities and controls are the finite differences of the positions, clipped to the bounds.
"""

from __future__ import annotations

import numpy as np

from planners.problem import Problem

GUESS_STAGGER_STEPS = 3


def smoothstep_positions(start: np.ndarray, goal: np.ndarray, landing_step: int, horizon: int) -> np.ndarray:
    """``(T+1, 2)`` positions ``p_k = start + s(k / L) (goal - start)``, held at the goal after ``L``."""
    tau = np.clip(np.arange(horizon + 1) / landing_step, 0.0, 1.0)
    s = 3 * tau**2 - 2 * tau**3
    return start[None, :] + s[:, None] * (goal - start)[None, :]


def push_out_of_obstacles(positions: np.ndarray, problem: Problem) -> np.ndarray:
    """Project points inside inflated obstacle discs radially onto their boundary."""
    out = positions.copy()
    inflate = problem.radius + problem.separation_margin
    for obs in problem.obstacles:
        offset = out - obs.center
        dist = np.linalg.norm(offset, axis=-1)
        limit = obs.radius + inflate
        inside = dist < limit
        safe_dist = np.where(dist > 0, dist, 1.0)
        direction = np.where(dist[:, None] > 0, offset / safe_dist[:, None], np.array([1.0, 0.0]))
        out[inside] = obs.center + direction[inside] * limit
    return out


def guess_durations(problem: Problem) -> list[int]:
    """``D_i = min(L_i, ceil(1.5 d_i / (v_max dt)) + GUESS_STAGGER_STEPS * rank_i)``."""
    dyn = problem.dynamics
    order = sorted(range(problem.n_agents), key=lambda i: (problem.agents[i].landing_step, i))
    rank = {agent: r for r, agent in enumerate(order)}
    durations = []
    for i, agent in enumerate(problem.agents):
        dist = float(np.abs(agent.goal[:2] - agent.x0[:2]).max())
        fastest = int(np.ceil(1.5 * dist / (dyn.v_max * dyn.dt)))
        durations.append(max(1, min(agent.landing_step, fastest + GUESS_STAGGER_STEPS * rank[i])))
    return durations


def initial_guess(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``(states (N, T+1, 4), controls (N, T, 2))`` of the documented guess."""
    T, dt, dyn = problem.horizon, problem.dynamics.dt, problem.dynamics
    states = np.zeros((problem.n_agents, T + 1, 4))
    controls = np.zeros((problem.n_agents, T, 2))
    for i, (agent, duration) in enumerate(zip(problem.agents, guess_durations(problem), strict=True)):
        pos = smoothstep_positions(agent.x0[:2], agent.goal[:2], duration, T)
        pos = push_out_of_obstacles(pos, problem)
        pos[0] = agent.x0[:2]
        pos[duration:] = agent.goal[:2]
        vel = np.zeros_like(pos)
        vel[:-1] = np.diff(pos, axis=0) / dt
        vel[0] = agent.x0[2:]
        vel[duration:] = 0.0
        vel = np.clip(vel, -dyn.v_max, dyn.v_max)
        states[i, :, :2], states[i, :, 2:] = pos, vel
        controls[i] = np.clip(np.diff(vel, axis=0) / dt, -dyn.u_max, dyn.u_max)
        controls[i, duration:] = 0.0
    return states, controls
