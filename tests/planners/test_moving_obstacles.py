"""Moving obstacles (aircraft on known trajectories): every stage keeps clear of them with the pair
margins, the problem refuses a start or goal they occupy, the scenario dict carries them, and the
safety check counts them. The obstacle is the executed trajectory of another agent of the same
problem, so it really is in the way: the agent flown alone comes closer to it than ``2r``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from separation_check import exact_distance

import planners
from planners import scenarios


@pytest.fixture(scope="module")
def crossing():
    """``compact-2``'s agent 1 with agent 0's executed trajectory (from the batch run) as a moving
    obstacle, and the batch outcome."""
    batch = scenarios.get("compact", n_agents=2)
    outcome = planners.run(batch, [1.0, 1.0], "P4")
    assert outcome.ok
    moving = planners.MovingObstacle(outcome.states[0], label="agent 0")
    problem = dataclasses.replace(
        batch, agents=batch.agents[1:], moving_obstacles=(moving,), horizon_steps=batch.horizon, name="crossing"
    )
    return problem, outcome


def test_the_obstacle_is_in_the_way(crossing):
    """Without the moving obstacle, agent 1 alone flies through agent 0's trajectory (so the rows are not idle)."""
    problem, _ = crossing
    alone = planners.run(dataclasses.replace(problem, moving_obstacles=()), [1.0], "P4")
    assert alone.ok
    moving = problem.moving_obstacles[0].states
    assert exact_distance(alone.states[0], moving, problem.dynamics.dt) < 2 * problem.radius


@pytest.mark.parametrize(
    ("variant", "options"),
    [("P4", {}), ("P6", {}), ("P2", {}), ("P4", {"stage1_solver": "ipopt"}), ("P4", {"inter_sample_safety": False})],
)
def test_every_stage_keeps_clear_of_it(crossing, variant, options):
    """Stage 1 (SCP or the NLP), the corridors and the execution keep the pair distance from the moving
    obstacle: ``2r + delta`` for the Stage-1 nominal, ``2r`` executed, between the samples too (an
    independent exact check), and the safety report measures the same; the identities hold."""
    problem, _ = crossing
    outcome = planners.run(problem, [1.0], variant, **options)
    assert outcome.ok, outcome.message
    moving, dt, r = problem.moving_obstacles[0].states, problem.dynamics.dt, problem.radius
    nominal = outcome.allocation.nominal.states[0]
    margin = 2 * r + problem.separation_margin
    assert np.linalg.norm(nominal[1:, :2] - moving[1:, :2], axis=1).min() >= margin - 1e-6
    executed = exact_distance(outcome.states[0], moving, dt)
    inter_sample = options.get("inter_sample_safety", True)
    assert executed >= (2 * r - 1e-6 if inter_sample else 2 * r - 0.05)
    if inter_sample:
        assert outcome.safety.min_moving_separation_continuous == pytest.approx(executed, abs=1e-9)
    assert (
        outcome.safety.min_moving_separation
        <= np.linalg.norm(outcome.states[0, :, :2] - moving[:, :2], axis=1).min() + 1e-12
    )
    assert not planners.check_outcome_identities(outcome.to_dict())


def test_leave_one_out_problems_keep_the_moving_obstacles(crossing):
    """A pivot problem keeps the commitments fixed: the same moving obstacles, the same horizon."""
    problem, _ = crossing
    agent = problem.agents[0]
    other = dataclasses.replace(agent, x0=agent.x0 + [0.0, 2.0, 0.0, 0.0], goal=agent.goal + [0.0, 2.0, 0.0, 0.0])
    two = dataclasses.replace(problem, agents=(agent, other))
    reduced = two.without(0)
    assert reduced.moving_obstacles == two.moving_obstacles
    assert reduced.horizon == two.horizon


def test_the_safety_check_counts_a_moving_obstacle(crossing):
    """Executed states that pass through the moving obstacle fail the check, with a reason."""
    problem, outcome = crossing
    through = np.array(outcome.states[0])  # agent 1 flying agent 0's own trajectory: distance 0
    controls = np.array(outcome.controls[0])
    report = planners.check_safety(problem, through[None], controls[None], continuous=True)
    assert not report.safe
    assert report.min_moving_separation == pytest.approx(0.0, abs=1e-12)
    assert any("moving obstacle" in v for v in report.violations)


def test_a_problem_refuses_a_start_or_goal_a_moving_obstacle_occupies(crossing):
    problem, _ = crossing
    agent, moving = problem.agents[0], problem.moving_obstacles[0]
    on_start = planners.MovingObstacle(np.tile(np.r_[agent.x0[:2] + [0.2, 0.0], 0.0, 0.0], (5, 1)))
    with pytest.raises(planners.ValidationError) as excinfo:
        dataclasses.replace(problem, moving_obstacles=(on_start,))
    assert excinfo.value.field == "agents[0].x0"
    late = np.tile(np.r_[agent.goal[:2], 0.0, 0.0], (problem.horizon + 1, 1))
    late[: agent.landing_step] = moving.states[: agent.landing_step] + [0.0, 5.0, 0.0, 0.0]  # on the pad from L on
    with pytest.raises(planners.ValidationError) as excinfo:
        dataclasses.replace(problem, moving_obstacles=(planners.MovingObstacle(late),))
    assert excinfo.value.field == "agents[0].goal"
    too_long = planners.MovingObstacle(np.zeros((problem.horizon + 2, 4)) + [20.0, 20.0, 0.0, 0.0])
    with pytest.raises(planners.ValidationError) as excinfo:
        dataclasses.replace(problem, moving_obstacles=(too_long,))
    assert excinfo.value.field == "moving_obstacles[0].states"
    for bad in (np.zeros((1, 4)), np.zeros((5, 3)), np.full((5, 4), np.nan)):
        with pytest.raises(planners.ValidationError) as excinfo:
            planners.MovingObstacle(bad)
        assert excinfo.value.field == "states"


def test_the_scenario_dict_carries_moving_obstacles(crossing):
    """A problem with moving obstacles round-trips through its dict bit for bit; one without writes no
    ``moving_obstacles`` key (its file is unchanged); an unknown key of a moving obstacle is named."""
    problem, _ = crossing
    data = planners.problem_to_dict(problem)
    again = planners.problem_from_dict(data)
    assert np.array_equal(again.moving_obstacles[0].states, problem.moving_obstacles[0].states)
    assert again.moving_obstacles[0].label == "agent 0"
    assert "moving_obstacles" not in planners.problem_to_dict(scenarios.get("compact"))
    data["moving_obstacles"][0]["state"] = data["moving_obstacles"][0].pop("states")
    with pytest.raises(planners.ValidationError) as excinfo:
        planners.problem_from_dict(data)
    assert excinfo.value.field == "moving_obstacles[0].state"
    assert "states" in excinfo.value.reason
