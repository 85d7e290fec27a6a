"""The cascaded PID recovers thrown starts and flies waypoints: the autopilot's fallback."""

import dataclasses
import functools
import math

import numpy as np
import pytest

from autopilot.control.allocation import Mixer, wrench_matrix
from autopilot.control.pid import CascadedPID, PIDGains, load_gains
from learn.envs import HoverBatch
from learn.task import HoverTask
from learn.trials import TrialConditions, run_trial, run_trials
from sitl.faults import FaultConfig, Randomisation
from vectorpilot.config import ConfigError, load_yaml
from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.rotations import yaw_error_rad

def test_pid_recovers_thrown_starts_in_at_least_98_of_100_trials(params, fanout):
    """The paper's ablation start: within 1 m of (0, 0, 3), attitude and (tilt-rotor) tilts
    within +-60 deg, |v| <= 1 m/s, |omega| <= 1 rad/s; reach 0.2 m inside 1500 steps."""
    results = run_trials(params, HoverTask.ablation(), functools.partial(CascadedPID, params), range(100),
                         fanout=fanout)
    reached = [r for r in results if r.reached and r.final_distance_m <= 0.2]
    failures = [(r.seed, round(r.final_distance_m, 2)) for r in results if r not in reached]
    assert len(reached) >= 98, f"{len(reached)}/100 reached and held the goal; failures (seed, final m): {failures}"


def test_tiltrotor_tilts_settle_to_zero_at_hover():
    from vectorpilot.vehicle import load_vehicle

    params = load_vehicle("tiltrotor")
    result = run_trial(params, HoverTask.ablation(max_steps=800), CascadedPID(params), seed=4, record=True)
    assert result.reached
    np.testing.assert_allclose(result.trajectory["tilt_rad"][-1], 0.0, atol=math.radians(1.0))


def test_pid_flies_a_sequence_of_waypoints(params):
    waypoints = [np.array(p) for p in ((0.0, 0.0, 5.0), (2.0, 0.0, 5.0), (2.0, 2.0, 6.0), (0.0, 2.0, 5.0), (0.0, 0.0, 5.0))]
    task = HoverTask.ablation(start_half_width_m=0.0, bound_half_width_m=3.0, goal_m=(0.0, 0.0, 5.0))
    batch = HoverBatch(params, task, 1, FaultConfig(), Randomisation())
    batch.seed(0, 0)
    batch.reset_envs([0])
    pid = CascadedPID(params)
    reached, steps = [], 0
    for target in waypoints:
        setpoint = Setpoint(position_m=target)
        for _ in range(1000):
            state = batch.vehicles.state(0)
            if np.linalg.norm(state.position_m - target) < 0.2 and np.linalg.norm(state.velocity_mps) < 0.3:
                reached.append(steps)
                break
            command = pid.update(state, setpoint, 0.01)
            batch.vehicles.step(command.thrust_n[None], command.tilt_rate_rads[None] if params.has_tilt else None)
            steps += 1
    assert len(reached) == len(waypoints), f"reached {len(reached)} of {len(waypoints)} waypoints"
    assert steps < 1500  # 15 s for 9 m of legs


class _Heading:
    """The PID asked to face `yaw_rad` at the hover task's goal, as a mission's waypoint asks it."""

    def __init__(self, pid, yaw_rad):
        self.pid, self.yaw_rad = pid, yaw_rad

    def reset(self):
        self.pid.reset()

    def update(self, state, setpoint, dt):
        return self.pid.update(state, dataclasses.replace(setpoint, yaw_rad=self.yaw_rad), dt)


def test_the_pid_reaches_the_goal_and_its_heading_through_a_30_ms_link_on_noisy_sensors(params):
    """The fallback must fly what the policy flies: with the tilts giving 30% of the lateral
    force, the tilt-rotor's PID spun in yaw through 3 periods of delay (38 deg median error)."""
    conditions = TrialConditions.flight(30.0)
    for seed in range(6):
        yaw = math.radians(110.0) * (1 if seed % 2 else -1)
        result = run_trial(params, HoverTask(), _Heading(CascadedPID(params), yaw), seed, conditions=conditions,
                           record=True)
        heading = [abs(math.degrees(yaw_error_rad(q, yaw))) for q in result.trajectory["quaternion_wxyz"][-100:]]
        assert result.reached and not result.left_bounds, f"seed {seed}: final {result.final_distance_m:.2f} m"
        assert max(heading) < 5.0, f"seed {seed}: heading {max(heading):.1f} deg off in the last second"


def hovering_state(params, **changes):
    state = VehicleState(time_s=0.0, position_m=np.array([0.0, 0.0, 3.0]), velocity_mps=np.zeros(3),
                         quaternion_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity_rads=np.zeros(3),
                         tilt_rad=np.zeros(4) if params.has_tilt else np.zeros(0))
    for key, value in changes.items():
        setattr(state, key, np.asarray(value, dtype=float))
    return state


def test_pid_holds_hover_with_hover_thrust(params):
    pid = CascadedPID(params)
    command = pid.update(hovering_state(params), Setpoint(position_m=np.array([0.0, 0.0, 3.0])), 0.01)
    np.testing.assert_allclose(command.thrust_n, params.hover_thrust_n, rtol=1e-9)
    if params.has_tilt:
        np.testing.assert_allclose(command.tilt_rate_rads, 0.0, atol=1e-12)


def test_pid_is_a_pure_function_of_its_inputs_after_reset(params):
    pid = CascadedPID(params)
    state = hovering_state(params, position_m=[0.3, -0.2, 2.5], angular_velocity_rads=[0.5, -0.2, 0.1])
    setpoint = Setpoint(position_m=np.array([0.0, 0.0, 3.0]))
    first = [pid.update(state, setpoint, 0.01).thrust_n for _ in range(5)]
    pid.reset()
    again = [pid.update(state, setpoint, 0.01).thrust_n for _ in range(5)]
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first[0], first[4])  # the integrators did act


def test_mixer_respects_rotor_limits_and_keeps_attitude_first(params):
    mixer = Mixer(params)
    tilt = np.zeros(4)
    thrust = mixer.allocate(40.0, np.array([1.5, 0.0, 0.0]), tilt)  # more than the rotors can do
    assert np.all((thrust >= params.thrust_min_n) & (thrust <= params.thrust_max_n))
    wrench = wrench_matrix(params, tilt) @ thrust
    assert wrench[3] == pytest.approx(1.5, rel=0.05)  # roll torque delivered, collective gave way
    assert wrench[2] < 40.0


def test_mixer_is_exact_when_nothing_saturates(params):
    mixer = Mixer(params)
    tilt = np.array([0.2, -0.1, 0.3, 0.0]) if params.has_tilt else np.zeros(4)
    thrust = mixer.allocate(16.0, np.array([0.1, -0.2, 0.05]), tilt)
    np.testing.assert_allclose(wrench_matrix(params, tilt)[2:] @ thrust, [16.0, 0.1, -0.2, 0.05], atol=1e-9)


def test_mixer_commands_a_degraded_motor_up_to_what_it_can_still_deliver(params):
    mixer = Mixer(params)
    mixer.motor_share[2] = 0.3
    tilt = np.zeros(4)
    hover = mixer.allocate(params.mass_kg * 9.81, np.zeros(3), tilt)
    delivered = hover * mixer.motor_share
    np.testing.assert_allclose(wrench_matrix(params, tilt)[2:] @ delivered, [params.mass_kg * 9.81, 0, 0, 0], atol=1e-6)
    assert hover[2] == pytest.approx(delivered[2] / 0.3)
    pitched = mixer.allocate(params.mass_kg * 9.81, np.array([0.0, -0.5, 0.0]), tilt) * mixer.motor_share
    assert pitched[2] <= 0.3 * params.thrust_max_n + 1e-9  # never asked for more than it has


def test_gains_load_from_yaml_and_reject_bad_fields(tmp_path):
    assert isinstance(load_gains("tiltrotor"), PIDGains)
    path = tmp_path / "gains.yaml"
    path.write_text("rate_p: [1, 2]\n")
    with pytest.raises(ConfigError, match="rate_p: expected 3 values"):
        load_yaml(PIDGains, path)


@pytest.mark.parametrize("kind", ["quadcopter", "tiltrotor"])
def test_the_wrench_matrix_is_the_vectorised_rotor_geometry_to_the_bit(kind):
    """wrench_matrix (Python floats, for the PID's speed) against the rotor geometry in
    numpy: d_i, then r_i x d_i + s_i (k_m/k_f) d_i, for tilts either side of zero."""
    from vectorpilot.rotations import cross
    from vectorpilot.vehicle import load_vehicle

    params = load_vehicle(kind)
    for tilt in np.random.default_rng(5).uniform(-1.0, 1.0, (50, 4)).tolist() + [[0.0, -0.0, 0.0, 0.0]]:
        tilt = np.array(tilt)
        s, c = np.sin(tilt), np.cos(tilt)
        about_x = np.array([True, False, True, False])
        axes = np.stack([np.where(about_x, 0.0, s), np.where(about_x, -s, 0.0), c], axis=1)
        positions = np.zeros((4, 3))
        positions[:, :2] = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]) * params.arm_length_m
        spin = np.asarray(params.spin_directions, dtype=float)[:, None]
        torques = cross(positions, axes) + spin * params.drag_torque_ratio_m * axes
        expected = np.concatenate([axes, torques], axis=1).T
        assert np.ascontiguousarray(wrench_matrix(params, tilt)).tobytes() == np.ascontiguousarray(expected).tobytes()
