"""Timing a real-time loop: kernel arrival stamps, missed ticks, the ground link's time budget."""

import socket
import time

import pytest

from vectorpilot import timing
from vectorpilot.timing import DurationHistogram, TickDeadlines, TimeBudget, recv_stamped, stamp_arrivals


def test_a_datagram_read_late_keeps_the_time_it_arrived():
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    assert stamp_arrivals(receiver)
    sender.sendto(b"warm-up", receiver.getsockname())  # the kernel turns stamping on lazily
    time.sleep(0.05)
    recv_stamped(receiver)
    sent = time.monotonic()
    sender.sendto(b"frame", receiver.getsockname())
    time.sleep(0.05)                                    # the reader is busy elsewhere
    data, _, arrival = recv_stamped(receiver)
    assert data == b"frame"
    assert arrival - sent < 0.02 and time.monotonic() - arrival > 0.04


def test_percentiles_of_the_histogram_are_bin_edges_and_the_maximum_is_exact():
    histogram = DurationHistogram()
    for value in [0.001] * 98 + [0.005, 0.2]:
        histogram.add(value)
    assert histogram.percentile(50) == pytest.approx(0.00101, abs=1e-5)
    assert histogram.percentile(99) == pytest.approx(0.00501, abs=1e-5)
    assert histogram.max_s == 0.2 and histogram.percentile(100) == 0.2
    assert DurationHistogram().percentile(99) == 0.0


def test_a_tick_is_missed_when_the_next_frame_comes_before_its_command_or_a_frame_is_passed_over():
    ticks = TickDeadlines()
    ticks.frame_arrived(0.000)
    ticks.command_sent(0.000, 0.002)
    ticks.frame_arrived(0.010)            # after the last command: in time
    ticks.command_sent(0.010, 0.021)      # the command took 11 ms ...
    ticks.frame_arrived(0.020)            # ... and the next frame was already there
    ticks.command_sent(0.020, 0.022)
    ticks.frame_arrived(0.030, passed_over=2)  # two frames waited: the older one never got a command
    ticks.command_sent(0.050, 0.051)
    assert (ticks.ticks, ticks.missed, ticks.skipped) == (4, 3, 2)
    assert ticks.response.max_s == pytest.approx(0.011)


def test_the_time_budget_refills_at_its_share_and_pays_back_an_overrun():
    budget = TimeBudget(share=0.25, burst_s=0.005, now=0.0)
    assert budget.available(0.0) == pytest.approx(0.005)
    budget.spend(0.007, 0.0)                                # overran by 2 ms
    assert budget.wait_s(0.0) == pytest.approx(0.008 + 1e-4)  # 2 ms at a quarter of the wall time
    assert budget.available(0.010) == pytest.approx(0.0005)
    assert budget.available(10.0) == pytest.approx(0.005)  # never more than the burst


def test_a_spent_budget_waits_for_a_whole_slice_before_the_work_runs_again():
    budget = TimeBudget(share=0.25, burst_s=0.005, now=0.0, slice_s=0.001)
    assert budget.wait_s(0.0) == 0.0
    budget.spend(0.007, 0.0)                                # overran by 2 ms
    assert budget.wait_s(0.0) == pytest.approx(0.012 + 1e-4)  # pay back 2 ms, then accrue 1 ms
    assert budget.wait_s(0.010) > 0                         # some credit again, but not a slice
    assert budget.wait_s(0.0121) == 0.0
    budget.spend(0.0001, 0.0121)                            # credit left: no slice to wait for
    assert budget.wait_s(0.0121) == 0.0


def test_the_clock_offset_is_read_once_per_refresh_period(monkeypatch):
    reads = []
    monkeypatch.setattr(timing, "_realtime_minus_monotonic", lambda: reads.append(1) or 100.0 + len(reads))
    offset = timing._ClockOffset()
    assert offset.at(10.0) == offset.at(10.0 + offset.REFRESH_S / 2) == 101.0
    assert offset.at(10.0 + offset.REFRESH_S) == 102.0 and len(reads) == 2
