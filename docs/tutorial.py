# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Does lying pay? In five minutes
#
# A notebook in text form ([jupytext](https://jupytext.readthedocs.io) percent format): open it in
# Jupyter with jupytext installed (`pip install -e ".[docs]"`), or run it as a plain script,
# `python docs/tutorial.py`. The test suite executes it cell by cell (`tests/test_tutorial.py`), so
# it stays true.
#
# It uses the small `compact` scenario with three aircraft (agents 0, 1 and 2) and asks one
# question four ways: does agent 2 gain by reporting its cost weights scaled by `lambda != 1`?
# Each cell prints the time it took; on the 2-core development machine the whole notebook takes
# about 30 s.
#
# Conventions (from [design.md](design.md#notation-and-signs)): agents are numbered from 0,
# `t_i > 0` is a payment, `u_i = -J_i(true) - t_i`, and the **gain** of a misreport is
# `u_i(misreport) - u_i(truth)`: positive means lying paid.

# %%
import time

import numpy as np

import planners
from planners import scenarios

started = time.perf_counter()


def took(cell_start: float) -> None:
    print(f"[cell took {time.perf_counter() - cell_start:.1f} s]")


problem = scenarios.get("compact", n_agents=3)
print(problem.name, "-", problem.n_agents, "agents,", problem.horizon, "steps of", problem.dynamics.dt, "s")

# %% [markdown]
# ## 1. One run
#
# Everyone truthful except agent 2, who reports its weights x100. P4 is the paper's mechanism: the
# full corridor pipeline with Clarke-pivot transfers. The outcome has every number per agent; the
# transfers and utilities satisfy their identities by construction (about 1 s).

# %%
t0 = time.perf_counter()
outcome = planners.run(problem, [1, 1, 100], variant="P4")
print("status", outcome.status, "| safe", outcome.safe, "| central calls", outcome.central_calls)
for i in range(problem.n_agents):
    print(
        f"agent {i}: reports x{outcome.multipliers[i, 0]:g}, true cost {outcome.true_cost[i]:10.1f}, "
        f"transfer {outcome.transfer[i]:8.1f}, utility {outcome.utility[i]:10.1f}"
    )
assert planners.check_outcome_identities(outcome.to_dict()) == []
took(t0)

# %% [markdown]
# ## 2. A sweep of agent 2's report
#
# The same question over a grid of `lambda`, under three variants: P1 (the pipeline without
# transfers), P4, and P6 (strategyproof by construction: the best of a few convex problems over
# corridors fixed before any report). The study API stores every run, so a second call would
# cost nothing (about 9 s).

# %%
import tempfile

from aam_vcg_env.studies import StudySettings
from aam_vcg_env.studies.sweep import run_sweep

t0 = time.perf_counter()
results = tempfile.mkdtemp(prefix="tutorial-")
sweep = run_sweep(
    StudySettings(out=f"{results}/sweep", workers=1, quiet=True, figures=False),
    scenario="compact",
    n_agents=3,
    variants=("P1", "P4", "P6"),
    agent=2,
    multipliers="0.1,0.3,3,10",
)
table = sweep.tables["agent"]
print(table.pivot(index="multiplier", columns="variant", values="gain").round(2))
took(t0)

# %% [markdown]
# Without transfers (P1), overstating pays: the gain grows with `lambda`. Under P4 the Clarke
# pivot charges agent 2 for the delay it imposes on the others, and under P6 no report gains
# anything beyond the solver's tolerance (`1e-6 |u|`).

# %%
t0 = time.perf_counter()
gains = table.pivot(index="multiplier", columns="variant", values="gain")
u_truth = table[(table["multiplier"] == 1.0)].set_index("variant")["utility"]
for variant in ("P1", "P4", "P6"):
    best = gains[variant].max()
    pays = best > 1e-6 * abs(u_truth[variant])
    print(f"{variant}: largest gain on the grid {best:9.3f} -> lying {'pays' if pays else 'does not pay'}")
took(t0)

# %% [markdown]
# ## 3. Best responses under P1, P4 and P6
#
# The environment wraps the mechanism; `agents.BestResponse` searches agent 2's best report with
# the others truthful: a log grid over `[0.01, 100]`, then a bounded Brent refinement in
# `log10 lambda`. The regret is `max(0, u_best - u_truth)` (about 11 s).

# %%
import aam_vcg_env
from agents import BestResponse

t0 = time.perf_counter()
for variant in ("P1", "P4", "P6"):
    env = aam_vcg_env.parallel_env(scenario="compact", n_agents=3, variant=variant)
    env.reset(seed=0)
    result = BestResponse(env, agent=2, grid_size=5, refine_tol=0.1).search()
    relative = result.regret / abs(result.truthful_utility)
    print(f"{variant}: best response x{result.multiplier:.3g}, regret {result.regret:.4g} ({relative:.1e} of |u|)")
took(t0)

# %% [markdown]
# ## 4. Can a learner find it? A short PPO run
#
# One agent learns its report with stable-baselines3's PPO in the single-learner environment
# (`aam_vcg_env/SingleReport-v1`), the others truthful, on a discrete grid of multipliers. The
# environment caches outcomes, so training costs one mechanism run per grid point plus PPO's own
# updates. Under P1 the policy should drift towards overstating (about 5 s; more steps sharpen
# it). Needs the `rl` extra.

# %%
import torch
from stable_baselines3 import PPO

t0 = time.perf_counter()
torch.set_num_threads(1)
single = aam_vcg_env.SingleReportEnv(
    learner=2, scenario="compact", n_agents=3, variant="P1", action_type="discrete", reward_mode="scaled"
)
model = PPO("MlpPolicy", single, n_steps=64, batch_size=64, learning_rate=3e-3, seed=0, device="cpu")
model.learn(total_timesteps=256)
observation, _ = single.reset(seed=0)
obs_tensor, _ = model.policy.obs_to_tensor(observation)
with torch.no_grad():
    probs = model.policy.get_distribution(obs_tensor).distribution.probs.numpy().ravel()
grid = np.array(single.codec.grid)
print("policy over the multipliers:", {f"x{g:g}": round(float(p), 3) for g, p in zip(grid, probs, strict=True)})
print(f"mass on overstating (lambda > 1): {probs[grid > 1].sum():.2f}")
took(t0)

# %% [markdown]
# ## Where to go next
#
# - [design.md](design.md): the mechanism, the variants and why P6 is truthful;
# - [studies.md](studies.md): the full-size Monte Carlo and best-response studies;
# - [rl.md](rl.md): every agent learning at once, with SB3 and TorchRL, and NashConv;
# - the [API reference](api.md).

# %%
print(f"whole tutorial: {time.perf_counter() - started:.0f} s")
