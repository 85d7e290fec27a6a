"""The supervisor's choice of controller, tick by tick, with the shipped policy and the PID."""

import time

import numpy as np
import pytest

from autopilot.control.pid import CascadedPID
from autopilot.control.policy import NumpyActor, PolicyController, paper_policy
from autopilot.supervisor import COMPUTE_CLOCK, PID, POLICY, Envelope, Supervisor
from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.vehicle import load_vehicle

PARAMS = load_vehicle("tiltrotor")
DT = 0.01


def hovering(t=0.0, position=(0.0, 0.0, 2.0), velocity=(0.0, 0.0, 0.0)):
    return VehicleState(t, np.asarray(position, float), np.asarray(velocity, float), np.array([1.0, 0, 0, 0]),
                        np.zeros(3), tilt_rad=np.zeros(4), rotor_thrust_n=np.full(4, PARAMS.hover_thrust_n))


SETPOINT = Setpoint(position_m=np.array([0.0, 0.0, 2.0]))


def supervisor(**kwargs):
    policy = PolicyController(PARAMS, NumpyActor.load(paper_policy("tiltrotor")))
    return Supervisor(policy, CascadedPID(PARAMS), Envelope(handback_s=0.5), **kwargs)


def run(sup, ticks, state=None, setpoint=SETPOINT):
    return [sup.update(state or hovering(), setpoint, DT, 0.0) for _ in range(ticks)]


def test_without_a_policy_the_pid_flies_and_says_why():
    sup = Supervisor(None, CascadedPID(PARAMS))
    decision = sup.update(hovering(), SETPOINT, DT, 0.0)
    assert decision.controller == PID and decision.reason == "no policy loaded"
    assert np.all(np.isfinite(decision.command.thrust_n))


def test_the_policy_flies_inside_the_envelope_after_the_handback_time():
    sup = supervisor()
    decisions = run(sup, 100)
    first_policy = next(i for i, d in enumerate(decisions) if d.controller == POLICY)
    assert first_policy == pytest.approx(0.5 / DT, abs=1)  # hysteresis from the start
    assert all(d.controller == POLICY for d in decisions[first_policy:])
    assert sum(d.switched for d in decisions) == 1


def test_non_finite_policy_output_hands_over_to_the_pid_in_the_same_tick():
    sup = supervisor()
    run(sup, 100)
    sup.policy.inject_non_finite = True
    decision = sup.update(hovering(), SETPOINT, DT, 0.0)
    assert decision.controller == PID and decision.switched
    assert decision.reason == "policy output not finite"
    assert np.all(np.isfinite(decision.command.thrust_n)) and np.all(np.isfinite(decision.command.tilt_rate_rads))


def test_a_policy_whose_own_output_is_not_finite_hands_over_to_the_pid_and_the_flight_goes_on():
    """Not injected: the network itself gives NaN (an ONNX graph can, whatever its file checks)."""
    sup = supervisor()
    run(sup, 100)
    sup.policy.actor._w["out.bias"][:] = np.nan   # the running network's own bias, in place
    decision = sup.update(hovering(), SETPOINT, DT, 0.0)
    assert decision.controller == PID and decision.switched
    assert decision.reason == "policy output not finite"
    assert np.all(np.isfinite(decision.command.thrust_n)) and np.all(np.isfinite(decision.command.tilt_rate_rads))
    assert all(d.controller == PID for d in run(sup, 10))


def test_leaving_the_envelope_switches_and_the_policy_returns_only_after_the_hysteresis():
    sup = supervisor()
    run(sup, 100)
    far = Setpoint(position_m=np.array([2.5, 0.0, 2.0]))
    decision = sup.update(hovering(), far, DT, 0.0)
    assert decision.controller == PID and "position error 2.50 m" in decision.reason
    back = run(sup, 100)
    returned = next(i for i, d in enumerate(back) if d.controller == POLICY)
    assert returned == pytest.approx(0.5 / DT, abs=1)
    assert all(d.reason.startswith("position error") for d in back[:returned])


def test_a_state_near_the_envelope_edge_does_not_chatter():
    sup = supervisor()
    run(sup, 100)
    speeds = [2.9, 3.1] * 50  # around the 3 m/s limit, tick by tick
    decisions = [sup.update(hovering(velocity=(v, 0, 0)), SETPOINT, DT, 0.0) for v in speeds]
    assert sum(d.switched for d in decisions) == 1  # out once, and not back while near the edge


def test_near_the_ground_the_pid_flies():
    sup = supervisor()
    decision = run(sup, 100, state=hovering(position=(0, 0, 0.1)), setpoint=Setpoint(position_m=np.array([0, 0, 0.1])))[-1]
    assert decision.controller == PID and "no ground in training" in decision.reason


def test_an_operator_request_and_a_missed_deadline_switch_to_the_pid():
    sup = supervisor()
    run(sup, 100)
    sup.settings.operator_pid = True
    assert sup.update(hovering(), SETPOINT, DT, 0.0).reason == "operator request"
    clock = iter(np.arange(0.0, 1e3, 0.004))  # every reading 4 ms after the last: the policy "takes" 4 ms
    slow = supervisor(deadline_s=0.003, clock=lambda: next(clock))
    decisions = run(slow, 100)
    assert all(d.controller == PID for d in decisions[60:])
    assert "missed its deadline" in decisions[-1].reason


class _Paused:
    """A policy whose update takes `seconds`: asleep (the OS gave its core away) or computing
    (`seconds` of its own CPU time, however busy the machine is)."""

    def __init__(self, policy, seconds, busy):
        self.policy, self.seconds, self.busy = policy, seconds, busy

    def __getattr__(self, name):
        return getattr(self.policy, name)

    def update(self, state, setpoint, dt):
        if self.busy:
            end = time.thread_time() + self.seconds
            while time.thread_time() < end:
                pass
        else:
            time.sleep(self.seconds)
        return self.policy.update(state, setpoint, dt)


@pytest.mark.parametrize("busy", [False, True], ids=["descheduled", "computing"])
def test_the_policy_misses_its_deadline_by_its_own_compute_not_by_the_time_the_os_takes_away(busy):
    policy = PolicyController(PARAMS, NumpyActor.load(paper_policy("tiltrotor")))
    sup = Supervisor(_Paused(policy, 0.012, busy), CascadedPID(PARAMS), Envelope(handback_s=0.0),
                     deadline_s=0.005, clock=COMPUTE_CLOCK)
    decisions = run(sup, 5)
    if busy:
        assert decisions[-1].controller == PID and "missed its deadline" in decisions[-1].reason
        assert sup.deadline_misses >= 1
    else:
        assert [d.controller for d in decisions] == [POLICY] * 5 and sup.deadline_misses == 0


def test_failsafes_act_once_per_loss_and_only_in_the_air():
    from autopilot.failsafe import Failsafe, FailsafeSettings
    from vectorpilot.modes import FlightMode

    safe = Failsafe(FailsafeSettings(link_loss_timeout_s=2.0, link_loss_action=2, battery_action=3))
    assert safe.check(10.0, 9.0, True, 1.0) == []
    lost = safe.check(12.5, 9.0, True, 1.0)
    assert [e.mode for e in lost] == [FlightMode.RTL] and "ground link lost" in lost[0].message
    assert safe.check(13.0, 9.0, True, 1.0) == []                      # reported once
    assert safe.check(14.0, 13.9, True, 1.0)[0].message == "ground link regained"
    assert [e.mode for e in safe.check(15.0, 14.9, True, 0.12)] == [FlightMode.RTL]   # low: return
    assert [e.mode for e in safe.check(16.0, 15.9, True, 0.05)] == [FlightMode.LAND]  # critical: land
    on_ground = Failsafe(FailsafeSettings(link_loss_action=3))
    assert [e.mode for e in on_ground.check(100.0, 0.0, False, 1.0)] == [None]       # warn only when landed
    assert Failsafe().check(100.0, 0.0, True, 0.01)[0].mode is None                  # PX4's defaults only warn


def test_the_geofence_acts_on_a_breach_once_and_reports_the_return():
    import numpy as np

    from autopilot.failsafe import Failsafe, FailsafeSettings
    from vectorpilot.mission import Fence
    from vectorpilot.modes import FlightMode

    safe = Failsafe(FailsafeSettings(fence=Fence(max_horizontal_m=10.0, max_altitude_m=5.0), fence_action=3))
    assert safe.check(0.0, None, True, 1.0, np.array([3.0, 4.0, 2.0])) == []
    breach = safe.check(0.1, None, True, 1.0, np.array([8.0, 7.0, 2.0]))
    assert [e.mode for e in breach] == [FlightMode.RTL] and "geofence breached" in breach[0].message
    assert safe.check(0.2, None, True, 1.0, np.array([8.0, 7.0, 2.0])) == []
    assert safe.check(0.3, None, True, 1.0, np.array([1.0, 1.0, 2.0]))[0].message == "back inside the geofence"
    assert [e.mode for e in safe.check(0.4, None, True, 1.0, np.array([0.0, 0.0, 6.0]))] == [FlightMode.RTL]
