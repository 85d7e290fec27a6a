"""Actuator health: do the motors deliver the thrust they are told to?

Each tick compares the commands with the motors' own feedback (ACTUATOR_OUTPUT_STATUS): a
motor whose thrust stays below 80% of what its commands should give through the known
motor lag, for 0.3 s, is degraded, and reported with the share it delivers. (The paper's
servo fault is not detected: the policy's tilt commands are so smooth that a servo keeping
its last accepted command moves almost as told - 3% of commanded ticks off, in a flight
measured with `--faulty-servo front` - so it is nearly harmless and not separable from
noise.) Pure: commands and states in, findings out; the loop reports them and applies
COM_ACT_FAIL_ACT.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vectorpilot.messages import ActuatorCommand, VehicleState
from vectorpilot.vehicle import ROTORS, VehicleParams

DEGRADED_SHARE = 0.8
DEGRADED_FOR_S = 0.3


@dataclasses.dataclass
class Finding:
    actuator: str       # "motor front", ...
    message: str


class ActuatorHealth:
    def __init__(self, params: VehicleParams):
        self.params = params
        self.expected = np.zeros(4)
        self._low_for = np.zeros(4)
        self._share = np.ones(4)
        self.motor_degraded = np.zeros(4, dtype=bool)

    def update(self, command: ActuatorCommand, state: VehicleState, dt: float, flying: bool) -> list[Finding]:
        findings = []
        p = self.params
        lag = 1.0 - math.exp(-dt / p.motor_time_constant_s)  # the simulator's exact first-order lag
        if flying:
            measured = state.rotor_thrust_n
            usable = self.expected > 0.2 * p.hover_thrust_n
            share = np.where(usable, measured / np.maximum(self.expected, 1e-9), 1.0)
            self._share = 0.9 * self._share + 0.1 * share
            low = usable & (share < DEGRADED_SHARE)
            self._low_for = np.where(low, self._low_for + dt, 0.0)
            for i in np.flatnonzero((self._low_for >= DEGRADED_FOR_S) & ~self.motor_degraded):
                self.motor_degraded[i] = True
                findings.append(Finding(f"motor {ROTORS[i]}", f"motor {ROTORS[i]} gives {self._share[i]:.0%} of its "
                                        "commanded thrust"))
        self.expected = self.expected + lag * (np.clip(command.thrust_n, p.thrust_min_n, p.thrust_max_n) - self.expected)
        return findings
