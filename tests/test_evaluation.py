"""The paper's experiments as functions: ablation bookkeeping, waypoints through the carrot."""

import functools

import numpy as np

from autopilot.control.carrot import carrot
from autopilot.control.pid import CascadedPID
from learn.evaluate import ABLATION_SEED0, fault_ablation, fly_waypoints, write_ablation
from learn.trials import faulty_servos_for, run_trial
from learn.task import HoverTask
from vectorpilot.vehicle import load_vehicle


def test_carrot_stays_within_reach_and_lands_on_near_targets():
    here = np.array([0.0, 0.0, 3.0])
    np.testing.assert_allclose(carrot(here, [10.0, 0.0, 3.0], 1.0), [1.0, 0.0, 3.0])
    np.testing.assert_allclose(carrot(here, [0.5, 0.0, 3.0], 1.0), [0.5, 0.0, 3.0])


def test_every_controller_meets_identical_starts_and_faulty_servos():
    params = load_vehicle("tiltrotor")
    task = HoverTask.ablation(max_steps=5)
    seed = ABLATION_SEED0 + 3
    a = run_trial(params, task, CascadedPID(params), seed, n_faulty_servos=2, record=True)
    b = run_trial(params, task, CascadedPID(params), seed, n_faulty_servos=2, record=True)
    assert a.faulty_servos == b.faulty_servos == faulty_servos_for(seed, 2)
    np.testing.assert_array_equal(a.trajectory["position_m"][0], b.trajectory["position_m"][0])
    assert len({faulty_servos_for(s, 1) for s in range(40)}) == 4  # the faulty servo varies by trial


def test_fault_ablation_counts_successes_per_column(tmp_path):
    params = load_vehicle("tiltrotor")
    table = fault_ablation(params, {"PID": functools.partial(CascadedPID, params)}, trials=4, counts=(1, 4), processes=1)
    assert set(table["PID"]) == {1, 4}
    assert all(0 <= n <= 4 for n in table["PID"].values())
    path = write_ablation(table, 4, tmp_path, {"paper": {1: 92, 4: 24}})
    text = path.read_text()
    assert "| paper | 92 | 24 |" in text and "| PID |" in text
    assert (tmp_path / "ablation.csv").read_text().startswith("controller,faulty_1,faulty_4,trials")


def test_pid_flies_far_waypoints_through_the_carrot():
    params = load_vehicle("tiltrotor")
    waypoints = [(0.0, 0.0, 3.0), (4.0, 0.0, 3.0), (4.0, 4.0, 4.0)]
    flight = fly_waypoints(params, CascadedPID(params), waypoints, max_steps=3000)
    assert len(flight["reached_steps"]) == 3
    step = np.diff(flight["position_m"], axis=0)
    assert np.linalg.norm(step, axis=1).max() < 0.1  # no jumps: a continuous flight at 100 Hz
