"""Timing a real-time loop over UDP: when a datagram really arrived, and how late ticks ran.

A process that was descheduled when a datagram came would otherwise take the moment it
read the datagram for the moment it arrived, and blame its peer for its own stall. The
kernel stamps every datagram as it is queued (SO_TIMESTAMPNS on Linux); `recv_stamped`
returns that stamp on the monotonic clock, so "did the answer come in time" is decided
by when it came, not by when the reader woke. Durations go into a fixed histogram, so a
loop that runs for hours keeps percentiles in constant memory.
"""

from __future__ import annotations

import socket
import struct
import sys
import time

import numpy as np

SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux's value; Python does not export the name
_ANCILLARY_BYTES = socket.CMSG_SPACE(16) if hasattr(socket, "CMSG_SPACE") else 64


def stamp_arrivals(sock: socket.socket) -> bool:
    """Ask the kernel to stamp each datagram this socket receives (Linux); False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


class _ClockOffset:
    """The real-time clock minus the monotonic one, read afresh every `REFRESH_S` rather than for
    every datagram (three clock reads each; the offset moves only by NTP's slew, at most 0.5 ms
    a second, so a 50 ms old offset is off by 25 µs at worst, and a stamp is never put later
    than the time it was read)."""

    REFRESH_S = 0.05

    def __init__(self):
        self._offset_s, self._until = 0.0, -float("inf")

    def at(self, now: float) -> float:
        if now >= self._until:
            self._offset_s, self._until = _realtime_minus_monotonic(), now + self.REFRESH_S
        return self._offset_s


def _realtime_minus_monotonic() -> float:
    """The offset between the two clocks, read back to back (again if this process was
    descheduled between the reads, which would skew it by the stall)."""
    for _ in range(3):
        before = time.time()
        mono = time.monotonic()
        after = time.time()
        if after - before < 1e-4:
            break
    return (before + after) / 2 - mono


_CLOCK_OFFSET = _ClockOffset()
_TIMESPEC = struct.Struct("qq")


def recv_stamped(sock: socket.socket, size: int = 65535) -> tuple[bytes, tuple, float]:
    """One datagram, its sender, and when it arrived (time.monotonic() seconds).

    Without a kernel stamp the arrival is the time of reading. The stamp is on the real-time
    clock; it is moved onto the monotonic one by their offset (`_ClockOffset`), and never put
    later than the time of reading."""
    if not hasattr(sock, "recvmsg"):
        data, sender = sock.recvfrom(size)
        return data, sender, time.monotonic()
    data, ancillary, _flags, sender = sock.recvmsg(size, _ANCILLARY_BYTES)
    now = time.monotonic()
    for level, kind, raw in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(raw) >= 16:
            seconds, nanoseconds = _TIMESPEC.unpack_from(raw)
            return data, sender, min(now, seconds + nanoseconds * 1e-9 - _CLOCK_OFFSET.at(now))
    return data, sender, now


def poll_stamped(sock: socket.socket, spin_s: float = 0.0) -> tuple[bytes, tuple, float] | None:
    """The next datagram if one comes within `spin_s`, polling without sleeping (a spinning core
    answers a datagram a few hundred microseconds away without two wake-ups); None otherwise.
    The socket is left non-blocking."""
    if sock.gettimeout() != 0.0:
        sock.setblocking(False)
    give_up = time.perf_counter() + spin_s
    while True:
        try:
            return recv_stamped(sock)
        except ConnectionRefusedError:
            continue  # an ICMP error for an earlier send, consumed by this read
        except (BlockingIOError, InterruptedError):
            if time.perf_counter() >= give_up:
                return None


class DurationHistogram:
    """Durations in 10 µs bins up to 0.1 s (longer ones in the last bin), with the exact maximum."""

    BIN_S = 1e-5
    BINS = 10_000

    def __init__(self):
        self.counts = np.zeros(self.BINS, dtype=np.int64)
        self.count = 0
        self.max_s = 0.0

    def add(self, seconds: float) -> None:
        seconds = max(seconds, 0.0)
        self.counts[min(int(seconds / self.BIN_S), self.BINS - 1)] += 1
        self.count += 1
        self.max_s = max(self.max_s, seconds)

    def percentile(self, q: float) -> float:
        """The upper edge of the bin holding the q-th percentile (0-100); 0 when empty."""
        if not self.count:
            return 0.0
        rank = int(np.ceil(q / 100.0 * self.count))
        index = int(np.searchsorted(np.cumsum(self.counts), max(rank, 1)))
        return self.max_s if index == self.BINS - 1 else min((index + 1) * self.BIN_S, self.max_s)

    def as_dict(self) -> dict[str, float]:
        """The count and the p50, p99 and max in milliseconds, for a JSON summary."""
        return {"count": self.count, "p50_ms": self.percentile(50) * 1e3, "p99_ms": self.percentile(99) * 1e3,
                "max_ms": self.max_s * 1e3}

    def describe_ms(self) -> str:
        return describe_durations(self.as_dict())


def describe_durations(durations: dict) -> str:
    """`DurationHistogram.as_dict()`'s figures in words (also read back from a JSON summary)."""
    return f"p50 {durations['p50_ms']:.3f} ms, p99 {durations['p99_ms']:.3f} ms, max {durations['max_ms']:.3f} ms"


class TickDeadlines:
    """A control loop's missed ticks: a tick is missed when the frame for the next tick arrived
    before this tick's command went out, or when a frame was passed over for a newer one.

    In lockstep the simulator waits for every answer and no tick can be missed; in real time
    a missed tick is one the vehicle flew on an older command."""

    def __init__(self):
        self.response = DurationHistogram()   # frame arrival to command sent
        self.ticks = 0
        self.missed = 0
        self.skipped = 0
        self.missed_at_s: list[float] = []    # when (monotonic) the frames of the first 1,000 missed ticks arrived
        self._last_sent_s: float | None = None

    def frame_arrived(self, earliest_arrival_s: float, passed_over: int = 0) -> None:
        """A new frame is to be answered; `earliest_arrival_s` is when the first frame newer than the
        last one answered arrived, `passed_over` how many came before the newest."""
        missed = passed_over + (self._last_sent_s is not None and earliest_arrival_s < self._last_sent_s)
        if missed and len(self.missed_at_s) < 1000:
            self.missed_at_s.append(earliest_arrival_s)
        self.missed += missed
        self.skipped += passed_over

    def command_sent(self, arrival_s: float, sent_s: float) -> None:
        self.ticks += 1
        self.response.add(sent_s - arrival_s)
        self._last_sent_s = sent_s

    def reset(self) -> None:
        """A new simulator run: the last command answered a frame of the old one."""
        self._last_sent_s = None


class TimeBudget:
    """A share of a loop's wall time for less urgent work, as a token bucket: credit accrues at
    `share` seconds per second up to `burst_s`, and what the work takes is spent from it (it may
    go below zero: the overrun is paid back before the work runs again). Once spent, the work
    waits until `slice_s` has accrued, not just the first microsecond: fewer, useful wake-ups."""

    def __init__(self, share: float, burst_s: float, now: float, slice_s: float = 0.0):
        self.share, self.burst_s, self.slice_s = share, burst_s, slice_s
        self.credit_s, self._at = burst_s, now
        self._refilling = False

    def available(self, now: float) -> float:
        self.credit_s = min(self.burst_s, self.credit_s + max(now - self._at, 0.0) * self.share)
        self._at = now
        return self.credit_s

    def spend(self, seconds: float, now: float) -> None:
        self.available(now)
        self.credit_s -= seconds
        self._refilling = self._refilling or self.credit_s <= 0

    def wait_s(self, now: float) -> float:
        """Seconds until the work may run (0: now, with `credit_s` to spend)."""
        needed = self.slice_s if self._refilling else 0.0
        credit = self.available(now)
        if credit > needed:
            self._refilling = False
            return 0.0
        return (needed - credit) / self.share + 1e-4
