"""The environment configuration: one documented default, merged with user overrides.

Keys (``default_config()``):

``scenario``            ``"paper-nominal"`` (default), any name of :mod:`planners.scenarios`,
                        a ``.json``/``.yaml`` file, a :class:`planners.Problem`, or
                        ``"paper-montecarlo"`` (a fresh draw at every round from the episode RNG).
``n_agents``            agent count for scenario families (``paper-scaling``, ``paper-montecarlo``,
                        ``compact``); ``None`` uses the family's default.
``variant``             one of ``planners.VARIANTS`` (default ``"P4"``; P6 is the strategyproof variant).
``action_type``         ``"continuous"``: ``Box(-1, 1)`` mapped linearly to ``log10 lambda`` in
                        ``[log10 lambda_min, log10 lambda_max]``; ``"discrete"``: an index into
                        ``multiplier_grid``.
``multiplier_range``    ``(lambda_min, lambda_max)``, default ``(0.01, 100)``.
``multiplier_grid``     the discrete multipliers, default ``logspace(-2, 2, 9)`` (contains 1).
``report``              ``"scalar"`` (one ``lambda_i``) or ``"per_term"`` (``lambda_Q``, ``lambda_R``).
``reward_mode``         ``"utility"`` (``u_i = -J_i - t_i``), ``"scaled"`` (``u_i / s_i``, with
                        ``s_i`` the agent's true cost of the Stage-1 initial guess in that scenario,
                        see :func:`aam_vcg_env.rewards.utility_scale`) or ``"gain"``
                        (``u_i - u_i(truthful)``, the others' actions fixed).
``rounds``              allocation rounds per episode (default 1: one-shot). With ``K > 1`` every
                        round draws a fresh scenario from the episode RNG and the observation
                        carries the agent's cumulative transfer and the round progress.
``failure_utility``     utility assigned to every agent, in units of ``s_i``, when the mechanism
                        reports a failure (no allocation, or a failed execution): default ``-10``,
                        i.e. ``u_i = -10 s_i``; then the reward mode applies as usual.
``pivot_failure``       ``"failure"`` (default): an outcome whose leave-one-out run failed after every
                        candidate passing order (status ``pivot_failed``) gets the failure utility,
                        so a failed pivot never turns an agent's game into P1's unnoticed;
                        ``"fallback"``: its utilities with the fallback pivot (zero transfer).
``mechanism_options``   keyword options of :func:`planners.run` (``pivot``, ``bounded_mixing``, ...);
                        ``{}`` is the planner's defaults, with safety between the samples too
                        (``{"inter_sample_safety": False}``: the paper's sampled-only safety).
``outcome_cache_size``  how many outcomes (keyed by scenario, variant, reports, options) to keep;
                        0 disables the cache.
``include_timings``     put wall-clock timings into ``infos`` (non-deterministic; default False).
``render_mode``         ``None``, ``"rgb_array"``, ``"human"`` (prints the table) or ``"ansi"``.
"""

from __future__ import annotations

from collections.abc import Mapping
from copy import deepcopy
from typing import Any

import numpy as np

import planners
from aam_vcg_env.rewards import PIVOT_FAILURE_MODES
from planners import ValidationError
from planners.errors import finite_number

ACTION_TYPES = ("continuous", "discrete")
REPORTS = ("scalar", "per_term")
REWARD_MODES = ("utility", "scaled", "gain")
RENDER_MODES = ("rgb_array", "human", "ansi")


def default_config() -> dict[str, Any]:
    """The documented defaults (a fresh dict each call)."""
    return {
        "scenario": "paper-nominal",
        "n_agents": None,
        "variant": "P4",
        "action_type": "continuous",
        "multiplier_range": (0.01, 100.0),
        "multiplier_grid": tuple(float(v) for v in np.logspace(-2, 2, 9)),
        "report": "scalar",
        "reward_mode": "utility",
        "rounds": 1,
        "failure_utility": -10.0,
        "pivot_failure": "failure",
        "mechanism_options": {},
        "outcome_cache_size": 256,
        "include_timings": False,
        "render_mode": None,
    }


def make_config(overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``default_config()`` updated with ``overrides``, every key validated."""
    config = default_config()
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(config))
    if unknown:
        raise ValidationError(unknown[0], f"unknown config key (known: {', '.join(config)})")
    config.update(deepcopy({k: v for k, v in overrides.items() if not isinstance(v, planners.Problem)}))
    config.update({k: v for k, v in overrides.items() if isinstance(v, planners.Problem)})
    _validate(config)
    return config


def _choice(config: dict, key: str, allowed: tuple) -> None:
    if config[key] not in allowed:
        raise ValidationError(key, f"expected one of {allowed}, got {config[key]!r}")


def _validate(config: dict[str, Any]) -> None:
    _choice(config, "variant", planners.VARIANTS)
    _choice(config, "action_type", ACTION_TYPES)
    _choice(config, "report", REPORTS)
    _choice(config, "reward_mode", REWARD_MODES)
    _choice(config, "pivot_failure", PIVOT_FAILURE_MODES)
    if config["render_mode"] is not None:
        _choice(config, "render_mode", RENDER_MODES)
    scenario = config["scenario"]
    if not isinstance(scenario, (str, planners.Problem)):
        raise ValidationError("scenario", f"expected a name, a file path or a planners.Problem, got {scenario!r}")
    n = config["n_agents"]
    if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1):
        raise ValidationError("n_agents", f"must be None or an integer >= 1, got {n!r}")
    lo_hi = config["multiplier_range"]
    try:
        lo, hi = (float(v) for v in lo_hi)
    except (TypeError, ValueError):
        raise ValidationError("multiplier_range", f"expected (lambda_min, lambda_max), got {lo_hi!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ValidationError("multiplier_range", f"need 0 < lambda_min < lambda_max, got {lo_hi!r}")
    config["multiplier_range"] = (lo, hi)
    try:
        grid = np.asarray(config["multiplier_grid"], dtype=float)
    except (TypeError, ValueError):
        raise ValidationError("multiplier_grid", f"not a list of numbers: {config['multiplier_grid']!r}") from None
    if grid.ndim != 1 or grid.size < 2 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
        raise ValidationError("multiplier_grid", "expected at least two positive finite multipliers")
    if np.any(np.diff(grid) <= 0):
        raise ValidationError("multiplier_grid", "must be strictly increasing")
    config["multiplier_grid"] = tuple(float(v) for v in grid)
    rounds = config["rounds"]
    if isinstance(rounds, bool) or not isinstance(rounds, (int, np.integer)) or rounds < 1:
        raise ValidationError("rounds", f"must be an integer >= 1, got {rounds!r}")
    config["failure_utility"] = finite_number(config["failure_utility"], "failure_utility")
    options = config["mechanism_options"]
    if not isinstance(options, Mapping):
        raise ValidationError("mechanism_options", "expected a mapping of planners.run options")
    try:
        planners.MechanismOptions.from_mapping(options)
    except ValidationError as exc:
        raise ValidationError(f"mechanism_options.{exc.field}", exc.reason) from None
    size = config["outcome_cache_size"]
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 0:
        raise ValidationError("outcome_cache_size", f"must be an integer >= 0, got {size!r}")
    if not isinstance(config["include_timings"], bool):
        raise ValidationError("include_timings", "must be True or False")
