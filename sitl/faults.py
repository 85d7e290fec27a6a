"""Faults and domain randomisation, all off by default, all seeded.

Servo fault (the paper's model, Sec. 5.2): at every control step a faulty tilt servo
accepts the new rate command with probability `servo_accept_probability` (0.4) and
otherwise keeps executing the last command it accepted (0 rad/s after a reset).

Motor fault: a rotor whose thrust is scaled by `motor_thrust_scale` (0.5 = half
thrust, 0 = dead motor).

Both start at `faults_from_s` of simulated time in the simulator process (0: from the
start), so a failure can strike in flight.

Wind: a force on the core, world frame: a constant mean plus a gust that is an
Ornstein-Uhlenbeck process with standard deviation `gust_std_n` and correlation
time `gust_time_constant_s`.

Domain randomisation: at every reset, mass (all bodies), inertia (all bodies), motor
time constant and thrust gain are each scaled by a factor drawn uniformly from its
range; (1, 1) turns a factor off.
"""

from __future__ import annotations

import dataclasses
import json

from sitl.sensors import SensorNoise
from vectorpilot.config import ConfigError, from_mapping, param
from vectorpilot.vehicle import ROTORS


@dataclasses.dataclass(frozen=True)
class FaultConfig:
    """Injected faults; the defaults inject none."""

    faulty_servos: tuple[str, ...] = param((), doc="tilt servos that follow commands only sometimes: front, left, back, right")
    servo_accept_probability: float = param(0.4, lo=0.0, hi=1.0, doc="chance per control step that a faulty servo takes the new command")
    motor_thrust_scale: tuple[float, ...] = param((1.0, 1.0, 1.0, 1.0), lo=0.0, hi=1.0, length=4,
                                                  doc="thrust multiplier per rotor: 1 healthy, 0 dead")
    faults_from_s: float = param(0.0, unit="s", lo=0.0, hi=1e6, doc="sitl: simulated time at which the servo and motor faults begin")
    wind_mean_n: tuple[float, ...] = param((0.0, 0.0, 0.0), unit="N", lo=-100.0, hi=100.0, length=3,
                                           doc="steady wind force on the core, world frame")
    gust_std_n: float = param(0.0, unit="N", lo=0.0, hi=100.0, doc="standard deviation of the gust force per axis")
    gust_time_constant_s: float = param(1.0, unit="s", lo=0.01, hi=100.0, doc="correlation time of the gust")

    def __post_init__(self) -> None:
        unknown = [s for s in self.faulty_servos if s not in ROTORS]
        if unknown:
            raise ConfigError(f"faulty_servos: unknown servo {unknown[0]!r} (known: {', '.join(ROTORS)})")

    @property
    def has_wind(self) -> bool:
        return self.gust_std_n > 0 or any(self.wind_mean_n)


def _check_range(name: str, value: tuple[float, ...]) -> None:
    if value[0] > value[1]:
        raise ConfigError(f"{name}: lower bound {value[0]:g} exceeds upper bound {value[1]:g}")


@dataclasses.dataclass(frozen=True)
class Randomisation:
    """Domain randomisation factors, drawn per vehicle at every reset; (1, 1) is off."""

    mass_scale: tuple[float, ...] = param((1.0, 1.0), lo=0.1, hi=10.0, length=2, doc="multiplier on every body's mass")
    inertia_scale: tuple[float, ...] = param((1.0, 1.0), lo=0.1, hi=10.0, length=2, doc="multiplier on every body's inertia")
    motor_time_constant_scale: tuple[float, ...] = param((1.0, 1.0), lo=0.1, hi=10.0, length=2, doc="multiplier on the motor lag")
    thrust_gain_scale: tuple[float, ...] = param((1.0, 1.0), lo=0.1, hi=10.0, length=2, doc="multiplier on every rotor's thrust")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _check_range(f.name, getattr(self, f.name))

    @property
    def changes_model(self) -> bool:
        return any(r != (1.0, 1.0) for r in (self.mass_scale, self.inertia_scale, self.motor_time_constant_scale))

    @property
    def enabled(self) -> bool:
        return self.changes_model or self.thrust_gain_scale != (1.0, 1.0)


@dataclasses.dataclass(frozen=True)
class LinkFaults:
    """What the sim link does to packets, both directions, seeded; none by default."""

    loss_probability: float = param(0.0, lo=0.0, hi=0.9, doc="chance that a datagram is dropped")
    duplicate_probability: float = param(0.0, lo=0.0, hi=1.0, doc="chance that a datagram is sent twice")
    delay_ms: float = param(0.0, unit="ms", lo=0.0, hi=1000.0, doc="extra latency of every datagram")
    jitter_ms: float = param(0.0, unit="ms", lo=0.0, hi=1000.0, doc="uniform extra latency on top, per datagram: reorders them")

    @property
    def enabled(self) -> bool:
        return self.loss_probability > 0 or self.duplicate_probability > 0 or self.delay_ms > 0 or self.jitter_ms > 0


@dataclasses.dataclass(frozen=True)
class ScriptedGust:
    """A force on the core for a while (a scripted gust, to test the fallback); none by default."""

    start_s: float = param(0.0, unit="s", lo=0.0, hi=1e6, doc="simulated time it starts")
    duration_s: float = param(0.0, unit="s", lo=0.0, hi=1e6, doc="how long it lasts (0 = no gust)")
    force_n: tuple[float, ...] = param((0.0, 0.0, 0.0), unit="N", lo=-200.0, hi=200.0, length=3, doc="world frame, ENU")

    def force_at(self, time_s: float) -> tuple[float, ...]:
        active = self.duration_s > 0 and self.start_s <= time_s < self.start_s + self.duration_s
        return self.force_n if active else (0.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class SimulatorFaults:
    """Everything `vectorpilot sitl --faults FILE.yaml` can inject (sensor noise included)."""

    vehicle: FaultConfig = dataclasses.field(default_factory=FaultConfig)
    link: LinkFaults = dataclasses.field(default_factory=LinkFaults)
    gust: ScriptedGust = dataclasses.field(default_factory=ScriptedGust)
    sensors: SensorNoise = dataclasses.field(default_factory=SensorNoise)

    def to_json(self) -> str:
        """One line of JSON, as a flight log's metadata records the simulator's faults."""
        return json.dumps(dataclasses.asdict(self), separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str, where: str = "faults") -> SimulatorFaults:
        """Read back `to_json()`; every value checked as a fault file's is."""
        try:
            mapping = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{where}: not valid JSON ({exc.msg} at character {exc.pos})") from None
        return from_mapping(cls, mapping, where)
