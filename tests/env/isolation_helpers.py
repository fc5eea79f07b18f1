"""Helpers of ``test_isolation.py`` that a child interpreter imports too (so pickles made in the
test process load in the child): a seeded scenario generator, canonical digests of episodes, and
the child's entry point ``python isolation_helpers.py MODE [ARG]``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle
import sys
from pathlib import Path

import numpy as np

import aam_vcg_env
import planners
from aam_vcg_env import scenarios


class JitteredCompact:
    """compact(N) redrawn every round from the episode RNG: per-agent cost scales in [1, 3] and start
    lateral offsets in [-0.1, 0.1] m (so seeds and rounds change the geometry, not just the weights)."""

    def __init__(self, n_agents: int = 2) -> None:
        self.n_agents = n_agents
        self.name = f"compact-{n_agents}-jittered"
        self.base = scenarios.compact(n_agents)

    def make_world(self) -> planners.Problem:
        return self.base

    def reset_world(self, world: planners.Problem, np_random: np.random.Generator) -> planners.Problem:
        scale = np_random.uniform(1.0, 3.0, size=world.n_agents)
        shift = np_random.uniform(-0.1, 0.1, size=world.n_agents)
        agents = tuple(
            dataclasses.replace(a, x0=a.x0 + np.array([0.0, d, 0.0, 0.0]), Q=s * a.Q, Qf=s * a.Qf, R=s * a.R)
            for a, s, d in zip(world.agents, scale, shift, strict=True)
        )
        return dataclasses.replace(world, agents=agents, name=self.name)


def _canonical(value):
    """JSON-ready, with every float as its exact hex form and arrays as (dtype, shape, hex bytes)."""
    if isinstance(value, np.ndarray):
        return ["array", str(value.dtype), list(value.shape), value.tobytes().hex()]
    if isinstance(value, (float, np.floating)):
        return ["float", float(value).hex()]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    return value


def digest(value) -> str:
    """sha256 of the canonical form: equal digests mean equal values, bit for bit."""
    return hashlib.sha256(json.dumps(_canonical(value), sort_keys=True).encode()).hexdigest()


# -- the two environments of the interleaving test ---------------------------------------------------------
def env_a():
    return aam_vcg_env.parallel_env(generator=JitteredCompact(2), rounds=3, variant="P4", outcome_cache_size=0)


def env_b():
    return aam_vcg_env.parallel_env(
        scenario="compact", n_agents=3, variant="P5", action_type="discrete", rounds=3, outcome_cache_size=0
    )


PROFILES_A = [(100.0, 0.01), (1.0, 1.0), (0.3, 7.0)]
PROFILES_B = [(8, 4, 0), (4, 4, 4), (0, 8, 2)]  # discrete indices into the default grid


def actions(env, profile) -> dict:
    if env.codec.action_type == "discrete":
        return dict(zip(env.agents, profile, strict=True))
    return {a: env.codec.to_action(m) for a, m in zip(env.agents, profile, strict=True)}


def step_digests(env, profiles) -> list[str]:
    return [digest(env.step(actions(env, profile))) for profile in profiles]


def solo(which: str) -> list[str]:
    env, profiles, seed = (env_a(), PROFILES_A, 1) if which == "A" else (env_b(), PROFILES_B, 2)
    return [digest(env.reset(seed=seed))] + step_digests(env, profiles)


def run_digest() -> str:
    """Outcomes of planners.run across variants and options (the JSON without timings, and the arrays)."""
    problem = scenarios.compact(2)
    parts = []
    for variant, options in (("P2", {}), ("P4", {}), ("P5", {}), ("P4", {"inter_sample_safety": False})):
        outcome = planners.run(problem, [1.0, 100.0], variant, **options)
        parts.append([outcome.to_dict(include_timings=False), outcome.states, outcome.allocation.mixing])
    return digest(parts)


def continue_pickled(path: str) -> list[str]:
    """Load a pickled environment and play the rest of :data:`PROFILES_A` (it has played one round)."""
    env = pickle.loads(Path(path).read_bytes())
    return step_digests(env, PROFILES_A[1:])


def main(argv: list[str]) -> None:
    mode = argv[0]
    if mode == "solo":
        result = {"A": solo("A"), "B": solo("B")}
    elif mode == "run":
        result = run_digest()
    elif mode == "continue":
        result = continue_pickled(argv[1])
    else:
        raise SystemExit(f"unknown mode {mode!r}")
    print(json.dumps(result))


if __name__ == "__main__":
    main(sys.argv[1:])
