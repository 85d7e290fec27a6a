"""The sensor estimator against the simulator's truth, in-process (the simulator's own sensor model)."""

import math

import numpy as np
import pytest

from autopilot.control.pid import CascadedPID
from autopilot.estimator import SensorEstimator
from sitl.sensors import SensorNoise
from sitl.world import SimWorld
from vectorpilot.messages import Setpoint
from vectorpilot.vehicle import load_vehicle


def attitude_error_deg(q, truth):
    return math.degrees(2 * math.acos(min(1.0, abs(float(np.dot(q, truth))))))


def fly(noise: SensorNoise, fly_on_estimate: bool, seconds: float = 12.0, vehicle: str = "tiltrotor"):
    params = load_vehicle(vehicle)
    sim = SimWorld(params, noise=noise, seed=3)
    estimator = SensorEstimator(sim.origin)
    pid = CascadedPID(params)
    errors = []
    targets = [np.array([0.0, 0.0, 2.0]), np.array([2.0, 1.0, 2.5])]
    fix = None
    for tick in range(int(seconds * 100)):
        frame = sim.frame()
        fix = sim.gps_fix(frame) or fix
        estimate = estimator.update(frame, fix, 0.01)
        truth = frame.state
        errors.append((np.linalg.norm(estimate.position_m - truth.position_m),
                       np.linalg.norm(estimate.velocity_mps - truth.velocity_mps),
                       attitude_error_deg(estimate.quaternion_wxyz, truth.quaternion_wxyz)))
        setpoint = Setpoint(position_m=targets[0 if tick < 600 else 1])
        command = pid.update(estimate if fly_on_estimate else truth, setpoint, 0.01)
        sim.apply(command)
        sim.step()
    return np.array(errors), sim.frame().state


def test_without_noise_the_estimate_follows_the_truth_through_takeoff_and_a_move():
    errors, _ = fly(SensorNoise(), fly_on_estimate=False)
    assert errors[:, 0].max() < 0.15      # position, m
    assert errors[:, 1].max() < 0.3       # velocity, m/s
    assert errors[:, 2].max() < 2.0       # attitude, deg


def test_with_typical_noise_the_errors_stay_small():
    errors, _ = fly(SensorNoise.typical(), fly_on_estimate=False)
    settled = errors[200:]
    assert np.median(settled[:, 0]) < 0.3 and settled[:, 0].max() < 0.8
    assert np.median(settled[:, 2]) < 2.0 and settled[:, 2].max() < 6.0


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_the_pid_flies_on_the_estimate_to_the_target(vehicle):
    _, final = fly(SensorNoise.typical(), fly_on_estimate=True, vehicle=vehicle)
    assert np.linalg.norm(final.position_m - [2.0, 1.0, 2.5]) < 0.5
