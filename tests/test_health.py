"""Actuator health: the paper's servo fault and weak motors are found from the actuators'
own feedback, and only the actuator that misbehaves is blamed."""

import numpy as np
import pytest

from autopilot.control import make_controller
from autopilot.health import ActuatorHealth, ServoModel
from learn.task import HoverTask, sample_initial_state
from sitl.faults import FaultConfig
from sitl.physics import VehicleBatch
from vectorpilot.messages import Setpoint
from vectorpilot.vehicle import ROTORS, load_vehicle

TILT = load_vehicle("tiltrotor")


def fly_and_watch(faulty=(), motor_scale=(1.0, 1.0, 1.0, 1.0), seconds=4.0, hold_every=0, controller="policy"):
    """Hover on the shipped controller from one of the paper's starts while the health
    monitor watches; every `hold_every`-th tick the simulator keeps the previous command
    (a late frame). Returns the findings."""
    vehicles = VehicleBatch(TILT, 1, faults=FaultConfig(faulty_servos=tuple(faulty), motor_thrust_scale=motor_scale),
                            rngs=[np.random.default_rng(3)])
    vehicles.reset(0, **sample_initial_state(HoverTask(), np.random.default_rng(5), 10**6, has_tilt=True))
    pilot, setpoint = make_controller(TILT, controller), Setpoint(position_m=np.asarray(HoverTask().goal_m))
    health, findings, sent = ActuatorHealth(TILT), [], None
    for k in range(int(seconds / TILT.timestep_s)):
        state = vehicles.state(0)
        command = pilot.update(state, setpoint, TILT.timestep_s)
        findings += health.update(command, state, TILT.timestep_s, armed=True, airborne=True)
        late = hold_every and k % hold_every == 0 and sent is not None
        applied = sent if late else command
        vehicles.step(applied.thrust_n[None], applied.tilt_rate_rads[None], 1)
        sent = applied
    return findings


@pytest.mark.parametrize("servo", ROTORS)
def test_the_faulty_servo_and_only_it_is_found(servo):
    findings = fly_and_watch(faulty=[servo])
    assert [f.actuator for f in findings] == [f"tilt servo {servo}"]
    assert findings[0].can_fly_on


def test_two_faulty_servos_are_both_found():
    assert sorted(f.actuator for f in fly_and_watch(faulty=["left", "back"])) == ["tilt servo back", "tilt servo left"]


@pytest.mark.parametrize("controller", ["policy", "pid"])
@pytest.mark.parametrize("late_every", [2, 3])
def test_healthy_servos_are_not_blamed_when_frames_come_late(controller, late_every):
    assert fly_and_watch(hold_every=late_every, controller=controller, seconds=8.0) == []


def test_a_motor_without_control_margin_is_told_apart_from_a_weak_one():
    weak = fly_and_watch(motor_scale=(1.0, 0.6, 1.0, 1.0), seconds=1.0)
    failing = fly_and_watch(motor_scale=(1.0, 1.0, 0.25, 1.0), seconds=1.0)
    assert [(f.actuator, f.can_fly_on) for f in weak] == [("motor left", True)]
    assert [(f.actuator, f.can_fly_on) for f in failing] == [("motor back", False)]


def test_the_servo_model_recovers_a_rate_the_same_whatever_tick_lengths_came_before():
    """A tick of another length (a late frame in real time) uses its own constants, and the next
    ordinary tick its own again: the rates are those of a model that never saw the others."""
    change = [0.003, -0.002, 0.0, 0.0011]
    for dt in (0.01, 0.02, 0.013, 0.01):
        seasoned = ServoModel(TILT)
        for earlier in (0.01, 0.02, 0.005):
            seasoned.applied_rate([0.0] * 4, earlier)
        seasoned.velocity = [0.0] * 4
        assert seasoned.applied_rate(change, dt) == ServoModel(TILT).applied_rate(change, dt)
