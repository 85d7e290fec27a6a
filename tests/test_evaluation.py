"""The paper's experiments as functions: ablation bookkeeping, waypoints through the carrot."""

import functools

import numpy as np

from autopilot.control.carrot import carrot
from autopilot.control.pid import CascadedPID
from learn.evaluate import ABLATION_SEED0, best_seed, distance_text, fault_ablation, fly_waypoints, hover_scores, write_ablation
from learn.trials import TrialConditions, faulty_servos_for, run_trial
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
    table = fault_ablation(params, {"PID": functools.partial(CascadedPID, params)}, trials=4, counts=(1, 4))
    assert set(table["PID"]) == {1, 4}
    assert all(0 <= n <= 4 for n in table["PID"].values())
    path = write_ablation(table, 4, tmp_path, {"paper": {1: 92, 4: 24}})
    text = path.read_text()
    assert "| paper | 92 | 24 |" in text and "| PID |" in text
    assert (tmp_path / "ablation.csv").read_text().startswith("controller,faulty_1,faulty_4,trials")


class FirstSight(CascadedPID):
    """The PID, remembering the first state it was shown in each trial."""

    seen: list = []

    def update(self, state, setpoint, dt):
        if not self.started:
            FirstSight.seen.append(state.position_m.copy())
            self.started = True
        return super().update(state, setpoint, dt)

    def reset(self):
        self.started = False
        super().reset()


def test_the_flight_conditions_table_flies_the_same_starts_through_a_late_link_on_sensor_noise(tmp_path):
    params = load_vehicle("tiltrotor")
    flight = TrialConditions.flight(30.0)
    assert flight.delay_steps == 3 and flight.sensing.enabled
    sights = []
    for conditions in (TrialConditions(), flight):
        FirstSight.seen = []
        fault_ablation(params, {"PID": functools.partial(FirstSight, params)}, trials=2, counts=(1,), conditions=conditions)
        sights.append(np.array(FirstSight.seen))
    ideal, noisy = sights
    offset = np.linalg.norm(noisy - ideal, axis=1)
    assert np.all((offset > 1e-3) & (offset < 0.3))   # the same starts, seen through the sensing bias and noise
    path = write_ablation({"PID": {1: 2}}, 2, tmp_path, name="ablation_flight", conditions="through a 30 ms link")
    assert path.name == "ablation_flight.md" and "inside 1500 steps, through a 30 ms link" in path.read_text()
    assert (tmp_path / "ablation_flight.csv").exists() and not (tmp_path / "ablation.md").exists()


def test_pid_flies_far_waypoints_through_the_carrot():
    params = load_vehicle("tiltrotor")
    waypoints = [(0.0, 0.0, 3.0), (4.0, 0.0, 3.0), (4.0, 4.0, 4.0)]
    flight = fly_waypoints(params, CascadedPID(params), waypoints, max_steps=3000)
    assert len(flight["reached_steps"]) == 3
    step = np.diff(flight["position_m"], axis=0)
    assert np.linalg.norm(step, axis=1).max() < 0.1  # no jumps: a continuous flight at 100 Hz


def test_hover_scores_every_seed_and_the_shipped_seed_is_chosen_on_the_selection_starts_only(tmp_path):
    import shutil

    from autopilot.control.policy import paper_policy
    from learn.experiment import run_dirs

    dirs = run_dirs(tmp_path, 0)
    for key, vehicle in (("quadcopter", "quadcopter"), ("developmental", "tiltrotor")):
        dirs[key].mkdir(parents=True)
        shutil.copyfile(paper_policy(vehicle), dirs[key] / "policy.npz")
    rows = hover_scores({0: dirs}, selection=range(100, 103), report=range(3))
    assert [(r["seed"], r["vehicle"], r["selection_of"], r["report_of"]) for r in rows] == \
        [(0, "quadcopter", 3, 3), (0, "tiltrotor", 3, 3)]
    assert all(0 <= r["report_reached"] <= 3 for r in rows)
    table = [{"seed": 0, "selection_reached": 199, "report_reached": 100}, {"seed": 0, "selection_reached": 150, "report_reached": 200},
             {"seed": 1, "selection_reached": 190, "report_reached": 0}, {"seed": 1, "selection_reached": 191, "report_reached": 0}]
    assert best_seed(table) == 1  # the weaker vehicle decides, and the report set never does


def test_a_final_distance_of_hundredths_of_a_millimetre_is_printed_as_such_not_as_zero():
    assert distance_text(5.6e-5) == "0.06 mm"   # a trained policy's median, which "0.0 cm" hid
    assert distance_text(0.00107) == "1.07 mm"
    assert distance_text(0.175) == "175 mm"
