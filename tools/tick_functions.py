"""What each per-tick function costs inside the tick, for one checkout or several side by side.

    python tools/tick_functions.py [--vehicle tiltrotor] [--ticks 3000] [--repeats 3] [CHECKOUT ...]
    git worktree add /tmp/before <old commit>; python tools/tick_functions.py /tmp/before .

A function timed warm, alone in a loop, costs a half to a third of what it costs in the tick,
where the rest of the tick has evicted its code and data from the caches; a change that is
faster warm can be no faster there. This flies `tools/tick_budget.py`'s in-process lockstep
(both processes' code back to back in one process, the real sim-link bytes over loopback UDP,
a real MCAP log, its warm-up left out) with a wrapper around each function of `TIMED` (about 0.3 us each, nested
ones included in their callers), and prints the microseconds of CPU time per tick each took,
inclusive of what it calls. Each checkout runs in its own process (its modules on
PYTHONPATH), the checkouts alternating in every repeat, the order turning; figures are medians
over the repeats. Each run also times one `mj_step` warm, the machine's speed of the moment:
`--relative` scales each run's figures by it (runs of one checkout here spread by a fifth).
A function a checkout does not have is left blank.
"""

from __future__ import annotations

import argparse
import collections
import importlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import tick_budget   # this folder's: its in-process lockstep flight and its mj_step floor

# (module, attribute path, label): the first half of the autopilot, the simulator's half, the after-tick
TIMED = (
    ("autopilot.simclient", "SimClient._parse", "autopilot: parse the frame"),
    ("vectorpilot.simlink", "_frame", "  the frame's arrays"),
    ("autopilot.flight_core", "FlightCore.control", "autopilot: control"),
    ("autopilot.navigator", "Navigator.update", "  navigator"),
    ("autopilot.supervisor", "Supervisor.update", "  supervisor"),
    ("autopilot.supervisor", "Supervisor._distrust", "    envelope"),
    ("autopilot.control.policy", "PolicyController.update", "    policy"),
    ("autopilot.control.trim", "SetpointTrim.update", "      setpoint trim"),
    ("autopilot.control.policy", "observe", "      observation"),
    ("autopilot.control.policy", "NumpyActor.__call__", "      actor"),
    ("autopilot.control.policy", "clip_one_action", "      action clip"),
    ("autopilot.control.policy", "scale_one_action", "      action scaling"),
    ("autopilot.simclient", "SimClient.send", "autopilot: send the command"),
    ("sitl.server", "SimServer._receive", "simulator: receive the command"),
    ("sitl.world", "SimWorld.step", "simulator: step"),
    ("sitl.physics", "VehicleBatch._command_one", "  actuator limits"),
    ("sitl.server", "SimServer._frame_datagram", "simulator: the next frame"),
    ("sitl.sensors", "SensorModel.read", "  sensors"),
    ("autopilot.process", "AutopilotProcess._after_tick", "autopilot: after-tick"),
    ("autopilot.flight_core", "FlightCore._actuator_health", "  actuator health"),
    ("autopilot.flight_core", "FlightCore._record", "  tick record"),
    ("autopilot.log_writer", "FlightLog.tick", "  log"),
    ("autopilot.ground_service", "GroundService.send_telemetry", "  telemetry"),
)
REFERENCE = "reference: one mj_step, warm"


def _wrap(totals: collections.Counter, module_name: str, path: str, label: str) -> bool:
    """Time `module.path` into totals[label]; False where the checkout has no such function."""
    owner = importlib.import_module(module_name)
    *parents, name = path.split(".")
    for parent in parents:
        owner = getattr(owner, parent, None)
    function = getattr(owner, name, None)
    if function is None:
        return False
    clock = time.thread_time

    def timed(*args, **kwargs):
        start = clock()
        try:
            return function(*args, **kwargs)
        finally:
            totals[label] += clock() - start
    setattr(owner, name, timed)
    return True


def measure(vehicle: str, ticks: int) -> dict[str, float]:
    """One flight in this process: microseconds of CPU per tick of each function of TIMED."""
    totals: collections.Counter = collections.Counter()
    present = [label for module, path, label in TIMED if _wrap(totals, module, path, label)]
    with tempfile.TemporaryDirectory() as folder:
        tick_budget.fly(vehicle, "truth", ticks, True, Path(folder), on_measuring=totals.clear)
    return {**{label: totals[label] / ticks * 1e6 for label in present}, REFERENCE: tick_budget.mj_step_us(vehicle)[0]}


def run_checkout(checkout: Path, vehicle: str, ticks: int) -> dict[str, float]:
    """`measure` in a process of its own on `checkout`'s modules."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    done = subprocess.run([sys.executable, __file__, "--one", "--vehicle", vehicle, "--ticks", str(ticks)], cwd=checkout,
                          env=env, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise SystemExit(f"{checkout}: the flight failed\n{done.stdout}{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkouts", nargs="*", type=Path, default=[Path(".")])
    parser.add_argument("--vehicle", default="tiltrotor", choices=["quadcopter", "tiltrotor"])
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--relative", action="store_true",
                        help="each run's figures scaled by the median reference over its run's (the machine's speed of "
                             "the moment divided out: here it moves by a fifth from one run to the next)")
    parser.add_argument("--one", action="store_true", help=argparse.SUPPRESS)   # a single flight of this process's modules
    args = parser.parse_args(argv)
    if args.one:
        print(json.dumps(measure(args.vehicle, args.ticks)))
        return 0
    runs: list[list[dict[str, float]]] = [[] for _ in args.checkouts]
    for repeat in range(args.repeats):
        # the order turns each repeat: a run measured first in a row came out slower here
        order = range(len(args.checkouts)) if repeat % 2 == 0 else reversed(range(len(args.checkouts)))
        for k in order:
            runs[k].append(run_checkout(args.checkouts[k].resolve(), args.vehicle, args.ticks))
    reference = statistics.median(run[REFERENCE] for checkout_runs in runs for run in checkout_runs)
    scale = (lambda run: reference / run[REFERENCE]) if args.relative else (lambda run: 1.0)
    print(f"{args.vehicle}: us of CPU per tick inside the in-process lockstep tick (inclusive; medians of "
          f"{args.repeats} runs of {args.ticks} ticks, the checkouts alternating"
          + (f"; each run scaled to a reference of {reference:.2f} us)" if args.relative else ")"))
    names = [str(checkout) for checkout in args.checkouts]
    print(f"  {'':<34}" + "".join(f"{name[-14:]:>15}" for name in names))
    for label in [label for _, _, label in TIMED] + [REFERENCE]:
        cells = []
        for checkout_runs in runs:
            values = [run[label] * (1.0 if label == REFERENCE else scale(run)) for run in checkout_runs if label in run]
            cells.append(f"{statistics.median(values):15.1f}" if values else f"{'':>15}")
        print(f"  {label:<34}" + "".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
