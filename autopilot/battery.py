"""The battery: a simple energy model, since the simulator has none (pure)."""

from __future__ import annotations

import dataclasses

from vectorpilot.config import param
from vectorpilot.messages import ActuatorCommand


@dataclasses.dataclass
class BatterySettings:
    capacity_ah: float = param(2.2, unit="Ah", lo=0.1, hi=100.0, ground="BAT_CAPACITY", scale=1000.0, doc="battery capacity, mAh")
    hover_current_a: float = param(12.0, unit="A", lo=0.0, hi=500.0, doc="current drawn in hover")


class Battery:
    """Current grows as thrust^1.5 (momentum theory) from the hover current; charge used is its integral."""

    def __init__(self, hover_thrust_n: float, settings: BatterySettings | None = None):
        self.settings = settings or BatterySettings()
        self.hover_thrust_n = hover_thrust_n
        self.used_ah = 0.0
        self.current_a = 0.0

    def update(self, command: ActuatorCommand, armed: bool, dt: float) -> None:
        if armed:
            share = sum(command.thrust_n.tolist()) / self.hover_thrust_n / 4   # np.sum's order, in floats
            self.current_a = 0.5 + self.settings.hover_current_a * max(share, 0.0) ** 1.5
        else:
            self.current_a = 0.0
        self.used_ah += self.current_a * dt / 3600.0

    @property
    def remaining(self) -> float:
        """The charge left, 0-1."""
        return max(0.0, 1.0 - self.used_ah / self.settings.capacity_ah)

    @property
    def voltage_v(self) -> float:
        return 14.0 + 2.8 * self.remaining
