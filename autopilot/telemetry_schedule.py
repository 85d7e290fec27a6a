"""When each telemetry stream is due, at the rates ground tools ask for (SET_MESSAGE_INTERVAL)."""

from __future__ import annotations

from autopilot.telemetry import STREAMS

MIN_INTERVAL_S = 0.01   # one control tick
CLOCK_TOLERANCE_S = 0.5e-6   # frames tell time in whole microseconds: a due time is met within rounding of its sum


class TelemetrySchedule:
    """Intervals and due times in simulated seconds, one per stream of `telemetry.STREAMS`."""

    def __init__(self):
        self.intervals = {msg_id: interval for msg_id, (_, interval) in STREAMS.items()}
        self.reset()

    def reset(self) -> None:
        """Every stream due within its first ticks (a new flight, or a restarted simulator whose
        clock went back), one tick apart in STREAMS' order: the 10 Hz streams then go out on
        ticks of their own, instead of all on one tick that takes the time of several."""
        self._next_due = {msg_id: k * MIN_INTERVAL_S for k, msg_id in enumerate(STREAMS)}

    def due(self, time_s: float) -> list[int]:
        """The streams due at `time_s`, each scheduled again one interval later."""
        due = [m for m, t in self._next_due.items() if time_s >= t - CLOCK_TOLERANCE_S and self.intervals[m] > 0]
        for msg_id in due:
            self._next_due[msg_id] = time_s + self.intervals[msg_id]
        return due

    def set_interval(self, msg_id: int, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL's rule for a stream of STREAMS: 0 the default rate, negative off,
        else that (finite) interval, at most one per tick."""
        if interval_us == 0:
            self.intervals[msg_id] = STREAMS[msg_id][1]
        elif interval_us < 0:
            self.intervals[msg_id] = 0.0
        else:
            self.intervals[msg_id] = max(interval_us * 1e-6, MIN_INTERVAL_S)
        self._next_due[msg_id] = 0.0
