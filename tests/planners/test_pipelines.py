"""Where the leave-one-out pipelines run: in this process, a process pool or Ray tasks on a local Ray
instance (``MechanismOptions.pipelines``); the numbers are the same bit for bit, and each pipeline's
wall time is reported where it ran."""

from __future__ import annotations

import numpy as np
import pytest

import planners
from planners import scenarios
from planners.mechanism.pools import shutdown_pools

ray = pytest.importorskip("ray")


@pytest.fixture
def local_ray():
    """A local Ray instance of 2 CPUs for the test, shut down after it."""
    started = not ray.is_initialized()
    yield
    if started and ray.is_initialized():
        ray.shutdown()
    shutdown_pools()


def test_ray_pipelines_give_the_in_process_numbers(local_ray, compact_run):
    serial = compact_run("P4")
    lam = serial.multipliers[:, 0]
    on_ray = planners.run(serial.problem, lam, "P4", pipelines="ray", workers=2)
    assert ray.is_initialized() and on_ray.ok and serial.ok
    for field in ("transfer", "pivot_cost", "reported_cost", "true_cost", "states", "controls"):
        np.testing.assert_array_equal(getattr(on_ray, field), getattr(serial, field), err_msg=field)
    assert on_ray.central_calls == serial.central_calls
    # each pipeline timed in its Ray task: the slowest and their sum
    assert 0 < on_ray.timings["pipeline_max_s"] <= on_ray.timings["pipeline_total_s"]


def test_each_pipeline_is_timed_where_it_ran(compact_run):
    outcome = compact_run("P4")
    assert 0 < outcome.timings["pipeline_max_s"] <= outcome.timings["pipeline_total_s"] <= outcome.timings["pivot_s"]
    assert 0 < outcome.timings["allocation_s"] <= outcome.timings["total_s"]


def test_pipelines_is_validated():
    with pytest.raises(planners.ValidationError, match="pipelines"):
        planners.run(scenarios.get("compact", n_agents=2), [1, 1], "P4", pipelines="cluster")
