"""The control delay a delay-input policy is told (`vectorpilot.observation`): how many control
periods late its command reaches the rotors.

It is measured on the sim link with MAVLink TIMESYNC, as PX4 measures a companion
computer's link: the autopilot sends a request stamped with its own clock (tc1 = 0, ts1 =
now, in ns), the simulator answers it over the same link its frames take, and the round trip
is the frames' delay plus however long the request waited in the simulator's loop. Waiting
only ever adds, so the smallest of the last few round trips is taken. The simulator flies
an answer from the step during which it arrives: a command answering a frame `d` seconds
old acts floor(d / period) periods late. In lockstep the simulator waits for every answer,
so the delay is 0 however slow the link. An airframe can declare its delay instead
(POL_DELAY_MS), as on a vehicle whose link answers no TIMESYNC.

Pure: the shell feeds it the round trips it measures.
"""

from __future__ import annotations

import collections
import dataclasses
import math

from vectorpilot.config import param
from vectorpilot.simlink import control_delay_periods

MEASURED = -1.0
WINDOW = 10            # round trips kept; at 5 requests a second, the last 2 s
LONGEST_S = 1.0        # a round trip longer than this is a stale answer, not the link's delay
REQUEST_EVERY_S = 0.2  # how often the shell asks (real time)


@dataclasses.dataclass
class LinkDelaySettings:
    delay_ms: float = param(MEASURED, unit="ms", lo=-1.0, hi=1000.0, ground="POL_DELAY_MS",
                            doc="delay-input policy: the control delay it is told; -1 = measured on the sim link "
                                "(TIMESYNC round trip in real time, 0 in lockstep)")


class LinkDelay:
    """The round trips measured, and the delay they give (or the declared one)."""

    def __init__(self, settings: LinkDelaySettings | None = None):
        self.settings = settings or LinkDelaySettings()
        self.round_trips: collections.deque[float] = collections.deque(maxlen=WINDOW)

    def add_round_trip(self, seconds: float) -> bool:
        """Take one measured round trip; False (and ignored) when it cannot be the link's."""
        if not (math.isfinite(seconds) and 0.0 <= seconds <= LONGEST_S):
            return False
        self.round_trips.append(seconds)
        return True

    def delay_s(self) -> float:
        """The declared delay, or the smallest round trip of the window (0 before the first)."""
        if self.settings.delay_ms >= 0.0:
            return self.settings.delay_ms * 1e-3
        measured = self.smallest_round_trip_s()
        return 0.0 if measured is None else measured

    def smallest_round_trip_s(self) -> float | None:
        """What the link measured, whatever is declared; None before the first answer."""
        return min(self.round_trips) if self.round_trips else None

    def periods(self, period_s: float) -> int:
        return control_delay_periods(self.delay_s(), period_s)
