"""What the simulator process did, once it stops: written as JSON (`sitl --summary PATH`) for
programs to read, and printed as sentences for people, both from this one record."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING

from vectorpilot.timing import describe_durations

if TYPE_CHECKING:  # a reader of summaries needs no simulator
    from sitl.server import LinkCounters

SHOWN = 10  # how many late frames and motor cuts the printed lines list


@dataclasses.dataclass(frozen=True)
class SimSummary:
    """The link counters of one run, as plain data: durations as {count, p50_ms, p99_ms, max_ms}."""

    vehicle: str
    mode: str                   # "lockstep" or "realtime"
    frames_sent: int
    commands_applied: int
    stale_dropped: int
    malformed: int
    resends: int
    peer_changes: int
    late_applied: int
    link_dropped: int
    link_duplicated: int
    late_frames: int
    late_log: list[dict]        # per late frame: time_s, sent_late_s, answer_after_s (None: no answer)
    safed_at_s: list[float]
    lateness: dict
    answer_delay: dict

    @classmethod
    def from_counters(cls, vehicle: str, lockstep: bool, counters: LinkCounters) -> SimSummary:
        late_log = [{"time_s": t, "sent_late_s": sent, "answer_after_s": answer} for t, sent, answer in counters.late_log]
        return cls(vehicle=vehicle, mode="lockstep" if lockstep else "realtime", frames_sent=counters.frames_sent,
                   commands_applied=counters.commands_applied, stale_dropped=counters.stale_dropped,
                   malformed=counters.malformed, resends=counters.resends, peer_changes=counters.peer_changes,
                   late_applied=counters.late_applied, link_dropped=counters.link_dropped,
                   link_duplicated=counters.link_duplicated, late_frames=counters.late_frames, late_log=late_log,
                   safed_at_s=list(counters.safed_at_s), lateness=counters.lateness.as_dict(),
                   answer_delay=counters.answer_delay.as_dict())

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=1)

    def write(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json() + "\n")

    @classmethod
    def read(cls, path: str | Path) -> SimSummary:
        return cls(**json.loads(Path(path).read_text()))

    def lines(self) -> list[str]:
        """The summary in the sentences `sitl` has always printed."""
        lines = [f"sitl: served {self.frames_sent} frames, applied {self.commands_applied} commands, "
                 f"dropped {self.stale_dropped} stale and {self.malformed} malformed, resent {self.resends}, "
                 f"link dropped {self.link_dropped} and duplicated {self.link_duplicated}"
                 + (f", {self.late_applied} late answers flown" if self.late_applied else "")]
        if not self.lateness["count"]:
            return lines
        lines.append(f"sitl: real time: {self.late_frames} frames without an answer in time; frame lateness "
                     f"{describe_durations(self.lateness)}; frame sent to answer arrived {describe_durations(self.answer_delay)}")
        if self.safed_at_s:
            shown = ", ".join(f"{t:.2f}" for t in self.safed_at_s[:SHOWN])
            lines.append(f"sitl: the autopilot went silent: motors cut at t = {shown}{_more(self.safed_at_s)} s")
        if self.late_log:
            shown = ", ".join(f"{late['time_s']:.2f} s (sent {late['sent_late_s'] * 1e3:+.1f} ms, "
                              + (f"answer after {late['answer_after_s'] * 1e3:.1f} ms)" if late["answer_after_s"] is not None
                                 else "no answer)")
                              for late in self.late_log[:SHOWN])
            lines.append(f"sitl: late frames at t = {shown}{_more(self.late_log)}")
        return lines


def _more(shown: list) -> str:
    return " ..." if len(shown) > SHOWN else ""
