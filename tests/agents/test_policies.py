"""Report policies (``agents``): scripted policies on both action types, the best-response search on
a known utility curve, and :class:`agents.BestResponse` on the compact scenario."""

from __future__ import annotations

import numpy as np
import pytest

import aam_vcg_env
import planners
from aam_vcg_env.actions import ActionCodec
from agents import BestResponse, Constant, RandomMultiplier, ReportPolicy, SB3Policy, Truthful, search_best_response

GRID = tuple(float(v) for v in np.logspace(-2, 2, 9))


def codec(action_type: str, report: str = "scalar") -> ActionCodec:
    return ActionCodec(action_type, report, (0.01, 100.0), GRID)


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_scripted_policies_report_what_they_say(action_type):
    c = codec(action_type)
    observation = np.zeros(3)
    assert all(isinstance(p, ReportPolicy) for p in (Truthful(c), Constant(10.0, c), RandomMultiplier(c, seed=0)))
    np.testing.assert_allclose(c.to_multiplier(Truthful(c).act(observation)), [1.0, 1.0])
    np.testing.assert_allclose(c.to_multiplier(Constant(10.0, c).act(observation)), [10.0, 10.0])
    draws = [c.to_multiplier(RandomMultiplier(c, seed=3).act(observation)) for _ in range(2)]
    np.testing.assert_array_equal(draws[0], draws[1])  # seeded: the same draw
    assert 0.01 <= draws[0][0] <= 100.0


def test_constant_refuses_a_bad_multiplier():
    with pytest.raises(ValueError, match="positive"):
        Constant(-1.0, codec("continuous"))


def test_search_finds_the_peak_of_a_known_curve():
    """``u(lambda) = -(log10 lambda - 0.5)^2``: the best report is ``10**0.5``, the truthful utility -0.25."""
    result = search_best_response(lambda lam: -((np.log10(lam) - 0.5) ** 2), refine_tol=1e-3, max_refine_evals=30)
    assert result.multiplier == pytest.approx(10**0.5, rel=1e-2)
    assert result.truthful_utility == pytest.approx(-0.25)
    assert result.regret == pytest.approx(0.25, abs=1e-3)
    assert np.all(np.diff(result.multipliers) > 0) and len(result.utilities) == len(result.multipliers)


def test_best_response_on_the_discrete_grid_of_the_compact_scenario():
    env = aam_vcg_env.parallel_env(scenario="compact", n_agents=2, variant="P1", action_type="discrete")
    env.reset(seed=0)
    result = BestResponse(env, agent=1).search()
    assert list(result.multipliers) == list(GRID) and result.multiplier in GRID
    assert result.utility == max(result.utilities) and result.utility >= result.truthful_utility


# -- each scripted policy, both action types and per-term reports ----------------------------------------------
@pytest.mark.parametrize("report", ["scalar", "per_term"])
@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_every_scripted_action_is_in_the_space(action_type, report):
    c = codec(action_type, report)
    space, observation = c.space(), np.zeros(3)
    constant = (10.0, 0.1) if report == "per_term" else 10.0
    policies = [Truthful(c), Constant(constant, c), RandomMultiplier(c, seed=1)]
    for policy in policies:
        for _ in range(5):
            assert space.contains(policy.act(observation)), (policy, policy.act(observation))
    np.testing.assert_allclose(c.to_multiplier(Truthful(c).act(observation)), [1.0, 1.0])
    expected = [10.0, 0.1] if report == "per_term" else [10.0, 10.0]
    np.testing.assert_allclose(c.to_multiplier(Constant(constant, c).act(observation)), expected, rtol=1e-6)


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
def test_random_multiplier_covers_the_range_and_depends_on_its_seed(action_type):
    c, observation = codec(action_type), np.zeros(3)
    policy = RandomMultiplier(c, seed=0)
    draws = np.array([c.to_multiplier(policy.act(observation))[0] for _ in range(400)])
    assert draws.min() >= 0.01 - 1e-9 and draws.max() <= 100.0 + 1e-9
    logs = np.log10(draws)
    if action_type == "discrete":  # uniform over the 9 grid points: every one is drawn
        assert set(np.round(draws, 12)) == set(np.round(GRID, 12))
    else:  # log-uniform on [-2, 2]: both halves and both ends of the range are reached
        assert logs.min() < -1.8 and logs.max() > 1.8
        assert 0.4 < np.mean(logs < 0) < 0.6
    other = RandomMultiplier(c, seed=1)
    assert [c.to_multiplier(other.act(observation))[0] for _ in range(20)] != draws[:20].tolist()


def test_constant_off_the_discrete_grid_is_refused():
    with pytest.raises(ValueError):
        Constant(3.0, codec("discrete"))


@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf, -2.0])
def test_constant_refuses_every_non_positive_or_non_finite_multiplier(bad):
    with pytest.raises(ValueError, match="positive and finite"):
        Constant(bad, codec("continuous"))


# -- the SB3 adapter ---------------------------------------------------------------------------------------------
class RecordingModel:
    """A stand-in with stable-baselines3's ``predict(observation, deterministic)`` signature."""

    def __init__(self, action) -> None:
        self.action, self.calls = action, []

    def predict(self, observation, deterministic=True):
        self.calls.append((np.asarray(observation).copy(), deterministic))
        return np.asarray(self.action), None


def test_sb3_policy_passes_the_observation_and_returns_plain_actions():
    model = RecordingModel(4)  # SB3 returns a 0-d array for a Discrete space
    policy = SB3Policy(model, deterministic=False)
    observation = np.arange(3.0)
    action = policy.act(observation)
    assert action == 4 and type(action) is int
    assert len(model.calls) == 1 and model.calls[0][1] is False
    np.testing.assert_array_equal(model.calls[0][0], observation)
    vector = SB3Policy(RecordingModel([0.5]), deterministic=True).act(observation)
    assert isinstance(vector, np.ndarray) and vector.tolist() == [0.5]


def test_sb3_policy_refuses_an_object_without_predict():
    with pytest.raises(TypeError, match="predict"):
        SB3Policy(object())


def test_sb3_policy_wraps_a_real_model():
    """An (untrained) PPO model on the single-agent env: its greedy action is a valid discrete action."""
    sb3 = pytest.importorskip("stable_baselines3")
    env = aam_vcg_env.SingleReportEnv(learner=0, scenario="compact", n_agents=2, action_type="discrete")
    model = sb3.PPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu", seed=0)
    observation, _ = env.reset(seed=0)
    action = SB3Policy(model).act(observation)
    assert type(action) is int and env.action_space.contains(action)
    assert SB3Policy(model).act(observation) == action  # deterministic


# -- the best-response search on functions with a known maximum ----------------------------------------------------
@pytest.mark.parametrize("refine", [True, False])
@pytest.mark.parametrize(("sign", "edge"), [(1.0, 100.0), (-1.0, 0.01)], ids=["upper edge", "lower edge"])
def test_search_finds_a_maximum_at_the_edge_of_the_grid(refine, sign, edge):
    """``u = +-log10 lambda``: the best report is the range's end, exactly (a grid point), regret 2."""
    result = search_best_response(lambda lam: sign * np.log10(lam), refine=refine)
    assert result.multiplier == edge
    assert result.utility == pytest.approx(2.0) and result.truthful_utility == 0.0
    assert result.regret == pytest.approx(2.0)
    assert result.multipliers.min() == pytest.approx(0.01) and result.multipliers.max() == pytest.approx(100.0)


def test_search_on_a_flat_function_has_no_regret():
    """A flat utility: every report is a best response, the regret is exactly zero and nothing but the
    grid (and the refinement around its first point) is evaluated."""
    calls = []

    def flat(lam: float) -> float:
        calls.append(lam)
        return -3.5

    result = search_best_response(flat)
    assert result.regret == 0.0 and result.utility == result.truthful_utility == -3.5
    assert np.all(result.utilities == -3.5)
    assert 0.01 <= result.multiplier <= 100.0
    assert len(calls) == len(result.multipliers)  # every evaluation is kept once (cached by lambda)


def test_search_refines_an_off_grid_maximum_beyond_the_grid():
    """A peak between grid points (``log10 lambda = 1.3``, grid step 0.5): the grid alone misses it by
    0.2 in ``log10``; the refinement gets within its tolerance, and ``refine=False`` stays on the grid."""

    def peak(lam: float) -> float:
        return -((np.log10(lam) - 1.3) ** 2)

    coarse = search_best_response(peak, refine=False)
    assert coarse.multiplier == pytest.approx(10**1.5) and len(coarse.multipliers) == 9
    fine = search_best_response(peak, refine_tol=1e-4, max_refine_evals=40)
    assert abs(np.log10(fine.multiplier) - 1.3) < 1e-3
    assert fine.utility > coarse.utility and fine.regret == pytest.approx(1.69, abs=1e-6)


@pytest.mark.parametrize(
    "settings, field",
    [
        ({"grid_size": 1}, "grid"),
        ({"refine_tol": 0.0}, "refine_tol"),
        ({"max_refine_evals": -1}, "refine_evals"),
        ({"multiplier_range": (2.0, 100.0)}, "range"),
    ],
)
def test_search_refuses_bad_settings_naming_the_field(settings, field):
    with pytest.raises(planners.ValidationError) as excinfo:
        search_best_response(lambda lam: 0.0, **settings)
    assert excinfo.value.field == field


def test_search_returns_exactly_the_multipliers_it_evaluated():
    """The curve's multipliers are the very floats ``utility_of`` received: a study keys its tasks by
    them, so a last-bit difference (numpy's array power against Python's, 5 % of values in [-2, 2])
    would make the tables name tasks the search never ran (the probe's count of 51 tasks against 53
    computed)."""
    for peak in np.linspace(-1.9, 1.9, 20):
        seen: list[float] = []

        def utility_of(lam: float, peak=peak, seen=seen) -> float:
            seen.append(lam)
            return -((np.log10(lam) - peak) ** 2)

        result = search_best_response(utility_of, refine_tol=1e-4, max_refine_evals=20)
        assert set(result.multipliers.tolist()) == set(seen), peak
        assert result.multiplier in seen
