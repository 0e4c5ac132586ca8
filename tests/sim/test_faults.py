"""Plant faults: a wheel stuck for a while. The loop keeps running on the controller's
commands, the fault shows in the record, and tracking recovers afterwards."""

import dataclasses

import numpy as np

from ddmpc.config import load_scenario
from ddmpc.metrics import compute_metrics, cross_track_errors_m
from ddmpc.runner import run_scenario
from ddmpc.sim import PlantConfig


def test_stuck_wheel_is_survived_and_recovered_from():
    scenario = load_scenario("sine")
    faulty = dataclasses.replace(scenario, plant=PlantConfig(stuck_wheel="left", stuck_from_s=8.0, stuck_until_s=10.0),
                                 controller={**scenario.controller, "type": "nmpc-rti"})
    run = run_scenario(faulty)
    assert run.steps == 300                                    # the loop ran to the end
    during = (run.t_s >= 8.0) & (run.t_s < 10.0)
    assert np.all(run.wheels[during, 0] == 0.0)                 # the fault is in the record ...
    assert np.array_equal(run.plant_fault, during)             # ... flagged step by step
    assert compute_metrics(run)["plant_fault_steps"] == 20
    assert np.any(np.abs(run.commands[during, 0]) > 0.05)      # while the controller kept commanding
    err = np.hypot(*(run.states[:-1, :2] - run.reference_time[:, :2]).T)
    assert err[during].max() > 0.02                            # it did set the robot back
    assert err[run.t_s > 20.0].max() < 0.01                    # and the robot caught up
    cte = cross_track_errors_m(run.states[1:, :2], run.path.xy_m)
    assert cte[run.t_s > 20.0].max() < 0.01
    assert compute_metrics(run)["solver_failures"] == 0
