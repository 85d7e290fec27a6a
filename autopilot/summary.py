"""The autopilot's summary of a run: written as JSON at exit (`--summary PATH`) for programs
(`vectorpilot fly`, the benchmarks, the tests), and printed for people from the same data."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from vectorpilot.timing import describe_durations


@dataclasses.dataclass
class ControlTiming:
    missed: int                       # ticks whose next frame arrived before their command went out
    passed_over: int                  # frames passed over for a newer one
    frame_to_command: dict            # {"count", "p50_ms", "p99_ms", "max_ms"}
    missed_at_monotonic_s: list[float]


@dataclasses.dataclass
class GroundCounts:
    received: int
    malformed: int
    incomplete: int                   # datagrams without a whole message
    rejected_unsigned: int            # for want of a valid signature
    shed: int                         # from senders further ahead than the port serves


@dataclasses.dataclass
class SimLinkCounts:
    malformed: int                    # bad CRCs, noise, cut packets
    rejected: int                     # whole frames refused (non-finite values, not a unit quaternion)
    duplicates: int                   # frames seen again (the simulator resends one it has no answer to)
    resets: int                       # the simulator's clock went backwards: it restarted
    round_trip_ms: float | None = None  # real time: the smallest recent TIMESYNC round trip (`autopilot.link_delay`)


@dataclasses.dataclass
class AutopilotSummary:
    vehicle: str
    controller: str
    estimator: str                                # "truth" or "sensors" (`autopilot.estimator`)
    ticks: int
    time_s: float | None                          # simulated time of the last frame; None: no frame came
    ticks_by_controller: dict[str, int]
    controller_switches: int
    deadline_misses: int
    final_position_m: list[float] | None          # the simulator's truth at the last frame
    wall_s: float | None                          # from the first frame to the last
    ticks_per_s: float | None
    control: ControlTiming
    ground: GroundCounts
    sim_link: SimLinkCounts
    hover_setpoint_m: list[float] | None = None   # a scripted hover's point ...
    hover_error_m: float | None = None            # ... and the final distance from it
    log: str | None = None
    notes: list[str] = dataclasses.field(default_factory=list)   # process set-up (garbage collector, scheduling)
    exit_code: int = 0

    @classmethod
    def of(cls, process, hover_m: np.ndarray | None = None) -> "AutopilotSummary":
        """From an `autopilot.process.AutopilotProcess` after its run."""
        core, port, d, sim = process.core, process.port, process.deadlines, process.sim
        round_trip_s = core.link_delay.smallest_round_trip_s()
        round_trip_ms = None if round_trip_s is None else round_trip_s * 1e3
        frame = core.frame
        position = frame.state.position_m if frame is not None else None
        wall = ticks_per_s = None
        if process.first_frame_wall is not None and core.ticks > 1:
            wall = process.last_frame_wall - process.first_frame_wall
            ticks_per_s = (core.ticks - 1) / max(wall, 1e-9)
        return cls(
            vehicle=process.params.kind, controller=process.options.controller, estimator=core.estimator_kind,
            ticks=core.ticks,
            time_s=frame.state.time_s if frame is not None else None, ticks_by_controller=dict(core.ticks_by_controller),
            controller_switches=core.supervisor.switches, deadline_misses=core.supervisor.deadline_misses,
            final_position_m=[float(v) for v in position] if position is not None else None, wall_s=wall,
            ticks_per_s=ticks_per_s,
            control=ControlTiming(d.missed, d.skipped, d.response.as_dict(), list(d.missed_at_s)),
            ground=GroundCounts(port.received, port.malformed, port.incomplete, port.rejected_unsigned, port.shed),
            sim_link=SimLinkCounts(sim.malformed, sim.rejected, sim.duplicates, sim.resets, round_trip_ms),
            hover_setpoint_m=[float(v) for v in hover_m] if hover_m is not None else None,
            hover_error_m=float(np.linalg.norm(position - hover_m)) if hover_m is not None and position is not None else None,
            log=str(process.log.path) if process.log and process.log.path else None)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=1)

    def write(self, path: str | Path) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(self.to_json())

    @classmethod
    def read(cls, path: str | Path) -> "AutopilotSummary":
        data = json.loads(Path(path).read_text())
        data["control"], data["ground"] = ControlTiming(**data["control"]), GroundCounts(**data["ground"])
        data["sim_link"] = SimLinkCounts(**data["sim_link"])
        return cls(**data)

    def describe(self) -> str:
        """The human summary: one line, as the process prints it."""
        if self.time_s is None:
            return "autopilot: no frames from the simulator"
        counts = ", ".join(f"{name} {n}" for name, n in self.ticks_by_controller.items() if n)
        text = (f"autopilot: {self.ticks} ticks to t = {self.time_s:.2f} s ({counts}) on the {self.estimator} estimator; "
                f"{self.controller_switches} controller "
                f"switches; {self.deadline_misses} deadline misses; final position "
                f"{' '.join(repr(v) for v in self.final_position_m)}")
        if self.wall_s is not None:
            text += f"; {self.wall_s:.2f} s wall from the first frame to the last ({self.ticks_per_s:.0f} ticks/s)"
        c, r = self.control, self.control.frame_to_command
        text += (f"; control ticks: {c.missed} missed ({c.passed_over} frames passed over for a newer one), "
                 f"frame-to-command {describe_durations(r)}")
        if self.hover_error_m is not None:
            text += f"; {self.hover_error_m * 100:.1f} cm from the setpoint"
        g = self.ground
        text += (f"; ground link: {g.received} messages received, {g.malformed} malformed dropped, "
                 f"{g.incomplete} datagrams without a whole message, {g.rejected_unsigned} rejected "
                 f"for want of a valid signature, {g.shed} shed from senders further ahead than it serves")
        s = self.sim_link
        text += (f"; sim link: {s.malformed} malformed and {s.rejected} refused frames dropped, {s.duplicates} "
                 f"duplicates, {s.resets} simulator restarts")
        if s.round_trip_ms is not None:
            text += f", round trip {s.round_trip_ms:.1f} ms (TIMESYNC)"
        if self.log:
            text += f"; log {self.log}"
        return text
