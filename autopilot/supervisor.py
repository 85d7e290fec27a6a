"""The supervisor: which controller flies this tick, and why (docs/architecture.md, "Fallback to PID").

The RL actor flies while it can be trusted; the PID takes over in the same tick when
there is no policy, the policy's output is not finite, the state is outside the envelope
the policy was trained on, the policy missed its compute deadline, an actuator has failed
or weakened beyond what the policy trained with, or the operator asks.
It hands back only after the state has stayed inside a tighter envelope for
`handback_s` (hysteresis), so a vehicle near the edge does not chatter between the two.
A policy trained on the ground (its file says so) flies from the first armed tick, lift-off
included, and down to the ground, where a paper policy leaves the lowest `min_height_m` to
the PID.

Pure apart from the clock it is given (for the deadline; lockstep runs pass none, since
there the simulator waits for the autopilot and no deadline can be missed).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import numpy as np

from vectorpilot.config import param
from vectorpilot.messages import ActuatorCommand, Setpoint, VehicleState
from vectorpilot.rotations import tilt_cosine, yaw_error_rad
from vectorpilot.small_vectors import max_abs_difference, norm

POLICY, PID = "policy", "pid"

COMPUTE_CLOCK = time.thread_time
"""The clock a real-time autopilot measures the policy's compute deadline with: the CPU time of
the thread that runs it. A wall clock also counts the time the OS gave the process's core to
another one; that delays the PID as much, and on a shared machine one such pause handed a
whole second of a mission to the PID (the hysteresis). The tick's own deadline is kept apart,
on the wall clock (vectorpilot.timing.TickDeadlines)."""
STARTING = "starting"   # the PID's reason before the policy first flies: a ground-trained policy lifts off at once


@dataclasses.dataclass
class Envelope:
    """The states the policy was trained on (learn.task's start distribution and bound cube), with margins."""

    position_error_m: float = param(1.5, unit="m", lo=0.1, hi=10.0, ground="SUP_ENV_POS",
                                    doc="policy envelope: position error (the training cube's half width)")
    speed_mps: float = param(3.0, unit="m/s", lo=0.1, hi=20.0, ground="SUP_ENV_SPEED",
                             doc="policy envelope: speed (training starts at <= 1 m/s; flights reach ~2)")
    tilt_deg: float = param(75.0, unit="deg", lo=5.0, hi=180.0, ground="SUP_ENV_TILT",
                            doc="policy envelope: tilt from vertical (starts at up to 60 deg roll/pitch)")
    rate_rads: float = param(6.0, unit="rad/s", lo=0.1, hi=50.0, ground="SUP_ENV_RATE", doc="policy envelope: body rate")
    heading_deg: float = param(90.0, unit="deg", lo=5.0, hi=180.0, ground="SUP_ENV_HDG",
                               doc="policy envelope: heading error, for a policy that tracks headings (trained within +-75 deg)")
    min_height_m: float = param(0.3, unit="m", lo=0.0, hi=5.0, ground="SUP_MIN_HGT",
                                doc="policy envelope: height above home for a policy that never trained on the ground "
                                    "(the PID lifts off and lands); a ground-trained policy flies down to it")
    handback_fraction: float = 0.6       # handing back needs this fraction of every limit
    handback_s: float = param(1.0, unit="s", lo=0.0, hi=30.0, ground="SUP_HANDBACK_S",
                              doc="time inside the tight envelope before the policy flies again")

    def violation(self, state: VehicleState, setpoint: Setpoint, ground_m: float, fraction: float = 1.0,
                  ground_trained: bool = False, tracks_heading: bool = False) -> str | None:
        error = max_abs_difference(setpoint.position_m, state.position_m)
        if error > self.position_error_m * fraction:
            return f"position error {error:.2f} m beyond {self.position_error_m * fraction:.2f} m"
        speed = norm(state.velocity_mps)
        if speed > self.speed_mps * fraction:
            return f"speed {speed:.2f} m/s beyond {self.speed_mps * fraction:.2f} m/s"
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, tilt_cosine(state.quaternion_wxyz)))))
        if tilt > self.tilt_deg * fraction:
            return f"tilt {tilt:.0f} deg beyond {self.tilt_deg * fraction:.0f} deg"
        rate = norm(state.angular_velocity_rads)
        if rate > self.rate_rads * fraction:
            return f"body rate {rate:.1f} rad/s beyond {self.rate_rads * fraction:.1f} rad/s"
        if tracks_heading:
            heading = abs(math.degrees(yaw_error_rad(state.quaternion_wxyz, setpoint.yaw_rad)))
            if heading > self.heading_deg * fraction:
                return f"heading error {heading:.0f} deg beyond {self.heading_deg * fraction:.0f} deg"
        height = min(state.position_m[2], setpoint.position_m[2]) - ground_m
        if not ground_trained and height < self.min_height_m / fraction:
            return f"height {height:.2f} m below {self.min_height_m / fraction:.2f} m (no ground in training)"
        return None


@dataclasses.dataclass
class SupervisorSettings:
    deadline_s: float = param(0.005, unit="s", lo=1e-4, hi=1e-2, ground="SUP_DEADLINE_MS", scale=1e3,
                              doc="policy compute deadline (real time), ms of the CPU time of the thread that runs it")
    operator_pid: bool = param(False, ground="SUP_FORCE_PID", doc="operator request: 1 = PID flies")


@dataclasses.dataclass
class Decision:
    command: ActuatorCommand
    controller: str
    reason: str            # why this controller flies ("" when the policy flies normally)
    switched: bool         # the controller changed this tick


class Supervisor:
    """Runs the policy or the PID each tick and says which and why."""

    def __init__(self, policy, pid, envelope: Envelope | None = None, deadline_s: float = 0.005,
                 clock: Callable[[], float] | None = None):
        self.policy, self.pid = policy, pid
        self.envelope = envelope or Envelope()
        self.settings = SupervisorSettings(deadline_s)
        self.clock = clock
        self.actuator_fault: str | None = None   # the policy never trained with it: the PID flies
        self.active = PID
        self.reason = STARTING if policy is not None else "no policy loaded"
        self._clear_s = 0.0
        self.switches = 0
        self.deadline_misses = 0

    def update(self, state: VehicleState, setpoint: Setpoint, dt: float, ground_m: float) -> Decision:
        was = self.active
        reason = self._distrust(state, setpoint, ground_m)
        if reason is None and was == PID and not (self.reason == STARTING and self._ground_trained):
            tight = self.envelope.violation(state, setpoint, ground_m, self.envelope.handback_fraction,
                                            self._ground_trained, self._tracks_heading)
            self._clear_s = 0.0 if tight else self._clear_s + dt
            if self._clear_s < self.envelope.handback_s:
                reason = self.reason  # the PID keeps flying, for the reason it took over, until the hysteresis passes
        command = None
        if reason is None:
            if was == PID:
                self.policy.reset()
            started = self.clock() if self.clock else 0.0
            command = self.policy.update(state, self._policy_setpoint(setpoint, ground_m), dt)
            elapsed = self.clock() - started if self.clock else 0.0
            if not (math.isfinite(sum(command.thrust_n.tolist())) and math.isfinite(sum(command.tilt_rate_rads.tolist()))):
                reason, command = "policy output not finite", None
            elif elapsed > self.settings.deadline_s:
                self.deadline_misses += 1
                reason, command = (f"policy missed its deadline ({elapsed * 1e3:.1f} ms > "
                                   f"{self.settings.deadline_s * 1e3:.1f} ms)", None)
        if command is None:
            if was != PID:
                self.pid.reset()
                self._clear_s = 0.0
            command = self.pid.update(state, setpoint, dt)
            self.active, self.reason = PID, reason
        else:
            self.active, self.reason = POLICY, ""
        switched = self.active != was
        self.switches += switched
        return Decision(command, self.active, self.reason, switched)

    def _distrust(self, state: VehicleState, setpoint: Setpoint, ground_m: float) -> str | None:
        if self.policy is None:
            return "no policy loaded"
        if self.settings.operator_pid:
            return "operator request"
        if self.actuator_fault:
            return self.actuator_fault
        return self.envelope.violation(state, setpoint, ground_m, ground_trained=self._ground_trained,
                                       tracks_heading=self._tracks_heading)

    @property
    def _ground_trained(self) -> bool:
        return self.policy is not None and self.policy.ground

    @property
    def _tracks_heading(self) -> bool:
        return self.policy is not None and self.policy.layout.heading_frame

    def _policy_setpoint(self, setpoint: Setpoint, ground_m: float) -> Setpoint:
        """A ground-trained policy lands on a setpoint no lower than the ground plane, as it
        trained (the navigator aims a landing under the ground so that the PID presses down)."""
        if not self._ground_trained or setpoint.position_m[2] >= ground_m:
            return setpoint
        return dataclasses.replace(setpoint, position_m=np.array([setpoint.position_m[0], setpoint.position_m[1], ground_m]))
