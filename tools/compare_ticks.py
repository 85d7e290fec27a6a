"""Do two flight logs record the same flight? Tick by tick: the simulator's state, the estimate,
the setpoint, the actuator command, the controller and its reason, mode and mission progress.

    python tools/compare_ticks.py OLD.mcap NEW.mcap

Used to check that a refactoring leaves a lockstep flight unchanged (a seeded lockstep flight
is deterministic). The ticks both logs hold are compared: `fly` stops the processes on the
wall clock once the mission is done, so one log may run a few ticks longer than the other.
Prints the first difference and exits 1, or says they are identical.
"""

from __future__ import annotations

import sys

from vectorpilot.flight_log import load_log

COMPARED = ("time_usec", "state", "sensors", "estimate", "setpoint", "observation", "action", "command", "controller",
            "reason", "armed", "mode", "landed", "mission")


def first_difference(a: list[dict], b: list[dict]) -> str | None:
    for index, (x, y) in enumerate(zip(a, b)):
        for key in COMPARED:
            if x.get(key) != y.get(key):
                return f"tick {index} (t = {x['time_s']:.2f} s), {key}: {x.get(key)!r} != {y.get(key)!r}"
    return None


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    a, b = (load_log(path, {"/tick"}).topic("/tick") for path in argv)
    difference = first_difference(a, b)
    if difference:
        print(f"differ: {difference}")
        return 1
    print(f"identical: the first {min(len(a), len(b))} ticks (the logs hold {len(a)} and {len(b)})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
