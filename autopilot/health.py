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
therefore not found). Measured on the square mission: healthy servos 1-3% of ticks,
the faulty one 79%.

Pure: commands and states in, findings out; the loop reports them and acts.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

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
    """The tilt servo as the simulator builds it: a velocity servo, first order in rate."""

    def __init__(self, params: VehicleParams):
        self.tau_s = (params.servo_armature_kgm2 + params.rotor_inertia_kgm2[0]) / params.servo_kv_nms
        self.velocity = np.zeros(4)

    def applied_rate(self, tilt_change_rad: np.ndarray, dt: float) -> np.ndarray:
        """The constant rate that moved the servos by `tilt_change_rad` in `dt`, from the
        model's velocity at its start; advances the model's velocity to the tick's end."""
        decay = math.exp(-dt / self.tau_s)
        carry = self.tau_s * (1.0 - decay)   # the angle a unit rate error adds before it decays
        rate = (tilt_change_rad - self.velocity * carry) / (dt - carry)
        self.velocity = rate + (self.velocity - rate) * decay
        return rate


class ActuatorHealth:
    def __init__(self, params: VehicleParams):
        self.params = params
        self.expected = np.zeros(4)
        self._low_for = np.zeros(4)
        self._share = np.ones(4)
        self.motor_degraded = np.zeros(4, dtype=bool)
        self.servo_faulty = np.zeros(4, dtype=bool)
        self._servo = ServoModel(params) if params.has_tilt else None
        self._sent = None            # (tilt at the command, the rate the servos were sent)
        self._previous_rate = None
        self._servo_ticks = [collections.deque(maxlen=SERVO_WINDOW) for _ in ROTORS]

    def update(self, command: ActuatorCommand, state: VehicleState, dt: float, *, armed: bool,
               airborne: bool) -> list[Finding]:
        """Motors are judged whenever armed (one that fails on the ground must stop a
        takeoff); servos only in the air, where the tilts are being flown."""
        findings = self._motors(state, dt, armed)
        if self._servo is not None:
            findings += self._servos(command, state, dt, airborne)
        p = self.params
        lag = 1.0 - math.exp(-dt / p.motor_time_constant_s)  # the simulator's exact first-order lag
        self.expected = self.expected + lag * (np.clip(command.thrust_n, p.thrust_min_n, p.thrust_max_n) - self.expected)
        return findings

    def _motors(self, state: VehicleState, dt: float, armed: bool) -> list[Finding]:
        if not armed:
            return []
        p = self.params
        measured = state.rotor_thrust_n
        usable = self.expected > 0.2 * p.hover_thrust_n
        share = np.where(usable, measured / np.maximum(self.expected, 1e-9), 1.0)
        self._share = 0.9 * self._share + 0.1 * share
        low = usable & (share < DEGRADED_SHARE)
        self._low_for = np.where(low, self._low_for + dt, 0.0)
        findings = []
        for i in np.flatnonzero((self._low_for >= DEGRADED_FOR_S) & ~self.motor_degraded):
            self.motor_degraded[i] = True
            reach = self._share[i] * p.thrust_max_n
            findings.append(Finding(f"motor {ROTORS[i]}", f"motor {ROTORS[i]} gives {self._share[i]:.0%} of its "
                                    f"commanded thrust (at most {reach:.1f} N, hover needs {p.hover_thrust_n:.1f} N)",
                                    can_fly_on=reach >= CONTROL_MARGIN * p.hover_thrust_n, motor=int(i),
                                    share=float(self._share[i])))
        return findings

    def _servos(self, command: ActuatorCommand, state: VehicleState, dt: float, airborne: bool) -> list[Finding]:
        p, tilt = self.params, np.asarray(state.tilt_rad, dtype=float)
        findings = []
        if self._sent is not None:
            sent_tilt, sent_rate = self._sent
            ran = self._servo.applied_rate(tilt - sent_tilt, dt)
            if airborne and self._previous_rate is not None:
                change = np.abs(sent_rate - self._previous_rate)
                excited = change > SERVO_EXCITATION_RADS
                ignored = np.abs(ran - sent_rate) > 0.5 * change
                for i in np.flatnonzero(excited):
                    others = excited & (np.arange(4) != i)
                    if others.any() and ignored[others].all():
                        continue  # every servo kept its old rate: the frame was late, not the servo
                    self._servo_ticks[i].append(bool(ignored[i]))
                shares = [sum(ticks) / SERVO_WINDOW if len(ticks) == SERVO_WINDOW else None
                          for ticks in self._servo_ticks]
                judged = [x for x in shares if x is not None]
                baseline = 2.0 * min(judged) + 0.1 if judged else 1.0  # what the model's errors explain
                for i, share in enumerate(shares):
                    if share is not None and not self.servo_faulty[i] and share > max(SERVO_IGNORED_SHARE, baseline):
                        self.servo_faulty[i] = True
                        findings.append(Finding(f"tilt servo {ROTORS[i]}", f"tilt servo {ROTORS[i]} ignores "
                                                f"{share:.0%} of its rate commands", can_fly_on=True))
            self._previous_rate = sent_rate
        # The rate the simulator will run: limited by the servo and by its end stops.
        rate = np.clip(command.tilt_rate_rads, -p.tilt_rate_max_rads, p.tilt_rate_max_rads)
        lower, upper = p.servo_end_stops(tilt, dt)
        rate = np.minimum(np.maximum(rate, lower), upper)
        self._sent = (tilt, rate)
        return findings
