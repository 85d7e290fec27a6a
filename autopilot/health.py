"""Actuator health: do the motors and tilt servos do what they are told?

Motors: a motor whose thrust (ACTUATOR_OUTPUT_STATUS) stays below 80% of what its
commands should give through the known motor lag, for 0.3 s, is degraded. Whether the
vehicle can fly on is physics: the motor must still reach 1.5 x its share of the hover
thrust, or the autopilot lands while it still can.

Tilt servos (the paper's fault: a servo that takes a new rate command only sometimes):
each tick the rate a servo actually ran at is recovered from its measured tilt through
the velocity-servo model (time constant = hinge inertia / kv), and compared with the rate
it was sent. A tick counts when the command changed enough to tell the two apart and
the other servos did follow theirs (so a late frame, which holds every servo's command,
is not blamed on one servo). A servo that ignores more than 30% of its last 100 such
ticks, and more than twice the best servo's share plus 10%, is faulty (when every servo
looks bad, the model or the link is to blame, not one servo; four faulty servos are
therefore not found). Measured with the model integrated as the simulator integrates
it: healthy servos 0-1% of ticks, and a servo that takes 40% of its commands (the paper's
fault) 59-65% (hover from a training start, policy and PID; the square mission's report).
With a continuous-time servo model, healthy servos of the shipped tilt-rotor policy showed
41-51%, and a 100-tick window at times blamed one of them.

Pure: commands and states in, findings out; the loop reports them and acts.
"""

from __future__ import annotations

import collections
import dataclasses
import math

from vectorpilot.messages import ActuatorCommand, VehicleState
from vectorpilot.vehicle import ROTORS, VehicleParams

DEGRADED_SHARE = 0.8
DEGRADED_FOR_S = 0.3
CONTROL_MARGIN = 1.5          # a degraded motor must still reach this multiple of its hover thrust
SERVO_EXCITATION_RADS = 2e-4  # a command change smaller than this cannot be told from model error
SERVO_WINDOW = 100            # excited ticks judged together
SERVO_IGNORED_SHARE = 0.3


@dataclasses.dataclass
class Finding:
    actuator: str       # "motor front", "tilt servo left", ...
    message: str
    can_fly_on: bool    # physics leaves a control margin; False: land now
    motor: int | None = None             # a degraded motor's index, and the share of its command it gives
    share: float = 1.0


class ServoModel:
    """The tilt servo as the simulator builds and integrates it: a velocity servo, first order
    in rate, stepped by MuJoCo's implicit Euler (exact for the velocity term, one physics step
    at a time). The continuous-time exponential it approximates differs by 20-30% of a rate
    change at the 10 ms step, enough to blame a healthy servo for half its commands."""

    def __init__(self, params: VehicleParams):
        self.inertia_kgm2 = params.servo_armature_kgm2 + params.rotor_inertia_kgm2[0]
        self.kv_nms = params.servo_kv_nms
        self.step_s = params.timestep_s
        self.velocity = [0.0] * 4
        self._dt = None   # the tick length `_coefficients` were computed for: a lockstep tick is always the same

    def _coefficients(self, dt: float) -> tuple[float, float]:
        """(decay, carry) of a tick of `dt`: the share of a rate error left at its end, and the
        angle a unit rate error adds over it."""
        if dt != self._dt:
            steps = max(1, round(dt / self.step_s))
            h = dt / steps
            keep = 1.0 / (1.0 + h * self.kv_nms / self.inertia_kgm2)   # each step keeps this share of the rate error
            decay = keep ** steps
            self._dt, self._decay, self._carry = dt, decay, h * keep * (1.0 - decay) / (1.0 - keep)
        return self._decay, self._carry

    def applied_rate(self, tilt_change_rad: list[float], dt: float) -> list[float]:
        """The constant rate that moved the servos by `tilt_change_rad` in `dt`, from the
        model's velocity at its start; advances the model's velocity to the tick's end."""
        decay, carry = self._coefficients(dt)
        span = dt - carry
        rate = [(change - v * carry) / span for change, v in zip(tilt_change_rad, self.velocity)]
        self.velocity = [r + (v - r) * decay for r, v in zip(rate, self.velocity)]
        return rate


class ActuatorHealth:
    """Four actuators at a time in plain floats: this runs every tick, and numpy's per-call cost
    on four-element arrays is most of its time (the arithmetic is the same IEEE doubles)."""

    def __init__(self, params: VehicleParams):
        self.params = params
        self.expected = [0.0] * 4
        self._low_for = [0.0] * 4
        self._share = [1.0] * 4
        self.motor_degraded = [False] * 4
        self.servo_faulty = [False] * 4
        self._servo = ServoModel(params) if params.has_tilt else None
        self._sent = None            # (tilt at the command, the rate the servos were sent)
        self._previous_rate = None
        self._servo_ticks = [collections.deque(maxlen=SERVO_WINDOW) for _ in ROTORS]
        self._servo_ignored = [0] * len(ROTORS)    # the True ticks in each window, kept as they come and go
        self._lag_dt, self._lag = None, 0.0        # the motor lag's share of a tick, for the tick length last seen

    def update(self, command: ActuatorCommand, state: VehicleState, dt: float, *, armed: bool,
               airborne: bool) -> list[Finding]:
        """Motors are judged whenever armed (one that fails on the ground must stop a
        takeoff); servos only in the air, where the tilts are being flown."""
        findings = self._motors(state, dt, armed)
        if self._servo is not None:
            findings += self._servos(command, state, dt, airborne)
        p = self.params
        if dt != self._lag_dt:
            self._lag_dt, self._lag = dt, 1.0 - math.exp(-dt / p.motor_time_constant_s)  # the simulator's exact first-order lag
        lag, low, high = self._lag, p.thrust_min_n, p.thrust_max_n
        self.expected = [e + lag * (min(max(t, low), high) - e) for e, t in zip(self.expected, command.thrust_n.tolist())]
        return findings

    def _motors(self, state: VehicleState, dt: float, armed: bool) -> list[Finding]:
        if not armed:
            return []
        p = self.params
        findings, usable_above = [], 0.2 * p.hover_thrust_n
        for i, measured in enumerate(state.rotor_thrust_n.tolist()):
            expected = self.expected[i]
            usable = expected > usable_above
            share = measured / max(expected, 1e-9) if usable else 1.0
            self._share[i] = 0.9 * self._share[i] + 0.1 * share
            self._low_for[i] = self._low_for[i] + dt if usable and share < DEGRADED_SHARE else 0.0
            if self._low_for[i] < DEGRADED_FOR_S or self.motor_degraded[i]:
                continue
            self.motor_degraded[i] = True
            reach = self._share[i] * p.thrust_max_n
            findings.append(Finding(f"motor {ROTORS[i]}", f"motor {ROTORS[i]} gives {self._share[i]:.0%} of its "
                                    f"commanded thrust (at most {reach:.1f} N, hover needs {p.hover_thrust_n:.1f} N)",
                                    can_fly_on=reach >= CONTROL_MARGIN * p.hover_thrust_n, motor=i,
                                    share=float(self._share[i])))
        return findings

    def _servos(self, command: ActuatorCommand, state: VehicleState, dt: float, airborne: bool) -> list[Finding]:
        p, tilt = self.params, state.tilt_rad.tolist()
        findings = []
        if self._sent is not None:
            sent_tilt, sent_rate = self._sent
            ran = self._servo.applied_rate([t - s for t, s in zip(tilt, sent_tilt)], dt)
            if airborne and self._previous_rate is not None:
                change = [abs(r - q) for r, q in zip(sent_rate, self._previous_rate)]
                excited = [i for i, c in enumerate(change) if c > SERVO_EXCITATION_RADS]
                if excited:
                    ignored = [abs(a - r) > 0.5 * c for a, r, c in zip(ran, sent_rate, change)]
                    self._count_servo_ticks(excited, ignored)
                    findings += self._faulty_servos()
            self._previous_rate = sent_rate
        # The rate the simulator will run: limited by the servo and by its end stops.
        limit, rate = p.tilt_rate_max_rads, []
        for r, t in zip(command.tilt_rate_rads.tolist(), tilt):
            lower, upper = p.servo_end_stops(t, dt)
            rate.append(min(max(min(max(r, -limit), limit), lower), upper))
        self._sent = (tilt, rate)
        return findings

    def _count_servo_ticks(self, excited: list[int], ignored: list[bool]) -> None:
        """Each excited servo's tick into its window, unless every other excited servo also kept
        its old rate: then the frame was late, not the servo."""
        others = len(excited) - 1
        ignoring = sum(ignored[j] for j in excited)
        for i in excited:
            if others and ignoring - ignored[i] == others:
                continue
            ticks = self._servo_ticks[i]
            if len(ticks) == SERVO_WINDOW:
                self._servo_ignored[i] -= ticks[0]
            ticks.append(ignored[i])
            self._servo_ignored[i] += ignored[i]

    def _faulty_servos(self) -> list[Finding]:
        """Servos newly found faulty: their full window ignores more than the model's errors explain."""
        shares = [count / SERVO_WINDOW if len(ticks) == SERVO_WINDOW else None
                  for count, ticks in zip(self._servo_ignored, self._servo_ticks)]
        judged = [x for x in shares if x is not None]
        if not judged:
            return []
        baseline = 2.0 * min(judged) + 0.1   # what the model's errors explain
        findings = []
        for i, share in enumerate(shares):
            if share is not None and not self.servo_faulty[i] and share > max(SERVO_IGNORED_SHARE, baseline):
                self.servo_faulty[i] = True
                findings.append(Finding(f"tilt servo {ROTORS[i]}", f"tilt servo {ROTORS[i]} ignores "
                                        f"{share:.0%} of its rate commands", can_fly_on=True))
        return findings
