"""The vehicle's physical parameters (Table 1 of the paper), one YAML file per vehicle.

Rotor order everywhere: front (+x), left (+y), back (-x), right (-y), the paper's
rotors 1-4 in the plus configuration. Rotors 1 and 3 tilt about the body x axis,
rotors 2 and 4 about the body y axis.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Literal

from vectorpilot.config import ConfigError, load_yaml, param

VEHICLE_DIR = Path(__file__).parent / "vehicles"
VEHICLES = ("quadcopter", "tiltrotor")
ROTORS = ("front", "left", "back", "right")
GRAVITY_MPS2 = 9.81


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one airframe; the MJCF model is compiled from these."""

    kind: Literal["quadcopter", "tiltrotor"] = param("quadcopter", doc="airframe: 4 thrusts, or 4 thrusts + 4 tilt rates")
    timestep_s: float = param(0.01, unit="s", lo=1e-4, hi=0.05, doc="physics step (Table 1)")
    mass_kg: float = param(1.5, unit="kg", lo=0.05, hi=50.0, doc="total mass, rotors included (Table 1)")
    rotor_mass_kg: float = param(0.05, unit="kg", lo=0.0, hi=5.0, doc="mass of each rotor assembly (motor, propeller, servo horn)")
    rotor_inertia_kgm2: tuple[float, ...] = param((2e-5, 2e-5, 3e-5), unit="kg m^2", lo=0.0, hi=1.0, length=3,
                                                  doc="principal inertia of each rotor assembly about its centre")
    core_inertia_kgm2: tuple[float, ...] = param((0.006, 0.006, 0.010), unit="kg m^2", lo=1e-6, hi=10.0, length=3,
                                                  doc="principal inertia of the core (frame, battery, electronics) about its centre")
    arm_length_m: float = param(0.13, unit="m", lo=0.02, hi=2.0, doc="centre of mass to rotor axis (Table 1)")
    thrust_min_n: float = param(0.0, unit="N", lo=0.0, hi=100.0, doc="lowest rotor thrust (Table 1)")
    thrust_max_n: float = param(15.0, unit="N", lo=0.1, hi=500.0, doc="highest rotor thrust (Table 1)")
    motor_time_constant_s: float = param(0.05, unit="s", lo=1e-4, hi=1.0, doc="first-order motor lag (Table 1)")
    drag_torque_ratio_m: float = param(0.025, unit="m", lo=0.0, hi=0.5,
                                       doc="k_m/k_f: rotor drag moment per newton of thrust")
    spin_directions: tuple[int, ...] = param((-1, 1, -1, 1), length=4,
                                             doc="sign of each rotor's drag moment along its thrust axis; opposite rotors share a sign")
    tilt_range_rad: float = param(math.pi / 3, unit="rad", lo=0.0, hi=math.pi / 2, doc="tilt limit, symmetric (Table 1)")
    tilt_rate_max_rads: float = param(2 * math.pi, unit="rad/s", lo=0.01, hi=50.0, doc="fastest tilt-servo rate, symmetric")
    servo_kv_nms: float = param(0.2, unit="N m s/rad", lo=1e-4, hi=100.0, doc="velocity-servo gain: torque per rad/s of rate error")
    servo_armature_kgm2: float = param(0.001, unit="kg m^2", lo=0.0, hi=1.0, doc="reflected servo inertia on each tilt hinge")

    def __post_init__(self) -> None:
        if self.thrust_max_n <= self.thrust_min_n:
            raise ConfigError(f"thrust_max_n ({self.thrust_max_n:g}) must exceed thrust_min_n ({self.thrust_min_n:g})")
        if any(s not in (-1, 1) for s in self.spin_directions):
            raise ConfigError(f"spin_directions must be -1 or +1 each, got {list(self.spin_directions)}")
        if sum(self.spin_directions) != 0 or self.spin_directions[0] != self.spin_directions[2]:
            raise ConfigError("spin_directions must alternate (front and back share a sign, left and right the other), "
                              f"got {list(self.spin_directions)}: yaw would be uncontrollable")
        if 4 * self.rotor_mass_kg >= self.mass_kg:
            raise ConfigError(f"rotor_mass_kg ({self.rotor_mass_kg:g}) x 4 leaves no mass for the core ({self.mass_kg:g} kg)")
        if 4 * self.thrust_max_n <= self.mass_kg * GRAVITY_MPS2:
            raise ConfigError(f"thrust_max_n ({self.thrust_max_n:g} N) x 4 cannot lift {self.mass_kg:g} kg")

    @property
    def has_tilt(self) -> bool:
        return self.kind == "tiltrotor"

    @property
    def n_actuators(self) -> int:
        return 8 if self.has_tilt else 4

    @property
    def hover_thrust_n(self) -> float:
        """F_h = m g / 4, equation (5) of the paper: the centre of the thrust action range."""
        return self.mass_kg * GRAVITY_MPS2 / 4.0

    def servo_end_stops(self, tilt_rad, period_s: float):
        """(slowest, fastest) tilt rate that keeps each servo inside its range for one control
        period from `tilt_rad`: the simulator's end stops, which the health monitor mirrors."""
        return (-self.tilt_range_rad - tilt_rad) / period_s, (self.tilt_range_rad - tilt_rad) / period_s

    @property
    def core_mass_kg(self) -> float:
        return self.mass_kg - 4 * self.rotor_mass_kg

    @property
    def inertia_kgm2(self) -> tuple[float, float, float]:
        """Principal inertia of the whole vehicle at zero tilt (core plus rotors at the arm ends)."""
        arm_term = self.rotor_mass_kg * self.arm_length_m ** 2
        core, rotor = self.core_inertia_kgm2, self.rotor_inertia_kgm2
        return (core[0] + 4 * rotor[0] + 2 * arm_term,
                core[1] + 4 * rotor[1] + 2 * arm_term,
                core[2] + 4 * rotor[2] + 4 * arm_term)


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    """Load a bundled vehicle by name ('quadcopter', 'tiltrotor') or any YAML file by path."""
    path = Path(name_or_path)
    if str(name_or_path) in VEHICLES:
        path = VEHICLE_DIR / f"{name_or_path}.yaml"
    elif not path.exists():
        raise ConfigError(f"unknown vehicle {str(name_or_path)!r}: give one of {', '.join(VEHICLES)} or a YAML file")
    return load_yaml(VehicleParams, path)
