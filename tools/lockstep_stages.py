"""Where the autopilot's time goes inside a real lockstep flight: which side holds the tick up.

    python tools/lockstep_stages.py [--vehicle tiltrotor] [--seconds 30] [--repeats 3] [--no-log]

`tools/tick_budget.py` runs both processes' code in one process, stage by stage; this flies
them as `bench lockstep` does, the simulator a process of its own (`python -m sitl`), and
times the autopilot's stages in its own loop (wall time, `time.perf_counter`, a wrapper
around each: about a microsecond added to each stage). A tick is then

    wait for the frame | parse it | control | send the command | after-tick (record, log, telemetry)

and the simulator's half (decode, step, encode the next frame) runs while the autopilot is
in its after-tick and its wait. When the wait is short beside the rest, the autopilot's own
CPU time bounds the rate; where the after-tick's slow ticks (telemetry, a log chunk) outlast
the simulator's half, the next frame waits for them. The wait splits into the loop's own
bookkeeping between an after-tick and the next control, and the time spent polling a socket
with no frame on it yet: the autopilot's idle. Beside them, the simulator's side: how long it
waits for each answer after sending its frame (p50 of its own summary), so the share of the
tick it computes. Means of each stage per tick, then the medians over the repeats; the first
200 ticks (start-up) are left out.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from autopilot.process import AutopilotOptions, AutopilotProcess
from sitl.summary import SimSummary
from vectorpilot.vehicle import load_vehicle
from vectorpilot_cli.harness import end_simulator, free_port

WARM_UP_TICKS = 200
STAGES = ("wait for the frame", "parse the frame", "control", "send the command", "after-tick")


def _timed(function, starts: list[float], durations: list[float]):
    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            starts.append(start)
            durations.append(time.perf_counter() - start)
    return timed


def fly(vehicle: str, seconds: float, log: bool, folder: Path) -> dict[str, float]:
    """Mean microseconds per tick of each stage, the after-tick's p50 and p90, and the ticks per second."""
    port, sim_summary = free_port(), folder / "sitl_summary.json"
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(port), "--duration",
                             str(seconds), "--summary", str(sim_summary)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    options = AutopilotOptions(log_path=str(folder / "stages.mcap") if log else None, state_dir=str(folder), sim_port=port,
                               gcs_bind=("127.0.0.1", 0), gcs_targets=[("127.0.0.1", free_port())], frame_timeout_s=1.0)
    pilot = AutopilotProcess(load_vehicle(vehicle), options)
    pilot.core.scripted_hover = np.array([0.0, 0.0, 1.0])
    times = {stage: ([], []) for stage in ("poll", "parse", "control", "send", "after")}   # (starts, durations)
    sim, core = pilot.sim, pilot.core
    sim.poll_frame = _timed(sim.poll_frame, *times["poll"])
    sim._parse = _timed(sim._parse, *times["parse"])
    core.control = _timed(core.control, *times["control"])
    sim.send = _timed(sim.send, *times["send"])
    pilot._after_tick = _timed(pilot._after_tick, *times["after"])
    try:
        pilot.run()
    finally:
        pilot.close()
        end_simulator(sitl)
    starts, durations = ({k: np.array(v[i]) for k, v in times.items()} for i in (0, 1))
    ticks = len(starts["control"]) - WARM_UP_TICKS - 1
    if ticks < 100 or core.controller != "policy":
        raise SystemExit(f"{vehicle}: the flight flew {len(starts['control'])} ticks ({core.controller}: {core.reason})")
    kept = slice(WARM_UP_TICKS, WARM_UP_TICKS + ticks)
    # between one tick's after-tick and the next tick's control: the wait for the frame, and its parse
    after_end = starts["after"][kept] + durations["after"][kept]
    next_control = starts["control"][WARM_UP_TICKS + 1:WARM_UP_TICKS + 1 + ticks]
    parse_in = (starts["parse"] >= after_end[0]) & (starts["parse"] < next_control[-1])
    parse = durations["parse"][parse_in].sum() / ticks
    poll_in = (starts["poll"] >= after_end[0]) & (starts["poll"] < next_control[-1])
    idle = durations["poll"][poll_in].sum() / ticks - parse   # polling before the frame came
    answer = SimSummary.read(sim_summary).answer_delay
    means = {"wait for the frame": (next_control - after_end).mean() - parse, "idle": idle, "parse the frame": parse,
             "control": durations["control"][kept].mean(), "send the command": durations["send"][kept].mean(),
             "after-tick": durations["after"][kept].mean()}
    after = durations["after"][kept] * 1e6
    return {**{stage: value * 1e6 for stage, value in means.items()},
            "ticks/s": (ticks - 1) / (next_control[-1] - next_control[0]),
            "after-tick p50": float(np.percentile(after, 50)), "after-tick p90": float(np.percentile(after, 90)),
            "simulator waits p50": answer["p50_ms"] * 1e3}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="tiltrotor", choices=["quadcopter", "tiltrotor"])
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-log", action="store_true", help="fly without the MCAP log")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        runs = [fly(args.vehicle, args.seconds, not args.no_log, Path(folder)) for _ in range(args.repeats)]
    median = {key: statistics.median(run[key] for run in runs) for key in runs[0]}
    busy = statistics.median(sum(run[s] for s in STAGES[1:]) / sum(run[s] for s in STAGES) for run in runs)
    print(f"{args.vehicle}, log {'off' if args.no_log else 'on'}: the autopilot's loop in lockstep, us per tick "
          f"(means; medians of {args.repeats} runs of {args.seconds:g} s)")
    for stage in STAGES:
        print(f"  {stage:<22} {median[stage]:7.1f}")
        if stage == STAGES[0]:
            print(f"    {'of which idle':<20} {median['idle']:7.1f}   (polling before the frame came; the rest is the loop's bookkeeping)")
    tick = sum(median[s] for s in STAGES)
    print(f"  {'tick':<22} {tick:7.1f}   ({median['ticks/s']:,.0f} ticks/s)")
    print(f"  after-tick p50 {median['after-tick p50']:.1f}, p90 {median['after-tick p90']:.1f}; "
          f"the autopilot busy {busy:.0%} of the tick, idle {median['idle'] / tick:.0%}")
    waits = median["simulator waits p50"]
    print(f"  the simulator waits p50 {waits:.0f} us for each answer: it computes about {max(tick - waits, 0.0) / tick:.0%} of the tick")
    return 0


if __name__ == "__main__":
    sys.exit(main())
