"""Process set-up for the real-time loops of sitl and autopilot.

The garbage collector's full passes scan every tracked object: after start-up (models,
policy, parameters, imports) that is a few milliseconds, a missed 10 ms tick when it
lands badly. `gc.freeze()` moves what start-up made out of the collector's sight, so
later passes see only what the loop allocates, which reference counting frees anyway.
A real-time scheduling class is asked for only on request: it needs CAP_SYS_NICE, and a
spinning SCHED_FIFO process can starve the machine's other work.
"""

from __future__ import annotations

import gc
import os


def prepare_loop(rt_priority: int = 0) -> list[str]:
    """Freeze start-up's objects; with rt_priority > 0 ask for SCHED_FIFO at that priority.
    Returns what the caller should print."""
    gc.collect()
    gc.freeze()
    notes = [f"garbage collector: {gc.get_freeze_count()} start-up objects frozen"]
    if rt_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
            notes.append(f"scheduling: SCHED_FIFO priority {rt_priority}")
        except (PermissionError, OSError, AttributeError) as exc:
            notes.append(f"scheduling: SCHED_FIFO refused ({exc.__class__.__name__}: {exc}); running at normal priority")
    return notes
