"""Where the time of one lockstep tick goes, stage by stage, in one process.

    python tools/tick_budget.py [--vehicle tiltrotor] [--estimator truth] [--ticks 3000] [--repeats 5] [--no-log]

Flies the scripted hover of `vectorpilot bench lockstep` (the policy holding (0, 0, 2)) with
the two processes' code run back to back in this one process, through the real sim-link
bytes over loopback UDP, and a real MCAP log, and times each stage of a tick in
microseconds of CPU time (median over the repeats of each stage's mean; CPU time, so that
other work on a shared machine does not count). Beside them, the floors:
`mujoco.mj_step` for one control period, the policy's forward pass, and one pymavlink
HIL_ACTUATOR_CONTROLS packed and parsed (half of `bench lockstep`'s ping-pong).

In lockstep the critical path of a tick is the simulator's half (decode the command, step,
encode the frame) plus the autopilot's control half (parse the frame, control, encode the
command); the autopilot's second half (record, log, telemetry) runs while the simulator steps.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from autopilot.process import AutopilotOptions, AutopilotProcess
from sitl.server import SimServer
from sitl.world import SimWorld
from vectorpilot.simlink import new_mavlink
from vectorpilot.vehicle import load_vehicle
from vectorpilot_cli.harness import free_port

STAGES = ("sim: frame, encode, send", "autopilot: receive, parse frame", "autopilot: control", "autopilot: encode, send command",
          "sim: receive, decode command", "sim: step", "autopilot: record, log, telemetry")
CRITICAL = STAGES[:6]
WARM_UP_TICKS = 100


def fly(vehicle: str, estimator: str, ticks: int, log: bool, folder: Path,
        on_measuring: Callable[[], None] | None = None) -> dict[str, float]:
    """Mean microseconds of CPU per tick of each stage over `ticks` ticks (after a second of warm-up;
    `on_measuring` is called as the measured ticks begin)."""
    params = load_vehicle(vehicle)
    server = SimServer(SimWorld(params), port=0)
    options = AutopilotOptions(estimator=estimator, log_path=str(folder / "tick_budget.mcap") if log else None,
                               state_dir=str(folder), sim_port=server.address[1], gcs_bind=("127.0.0.1", 0),
                               gcs_targets=[("127.0.0.1", free_port())])
    pilot = AutopilotProcess(params, options)
    pilot.core.scripted_hover = np.array([0.0, 0.0, 2.0])
    totals = dict.fromkeys(STAGES, 0.0)
    clock = time.thread_time  # CPU time of this thread: a shared machine that deschedules it does not count
    try:
        pilot.sim.hello()
        if not server._receive(1.0) and server.peer is None:
            raise RuntimeError("the simulator did not hear the autopilot's hello")
        for tick in range(ticks + WARM_UP_TICKS):
            if tick == WARM_UP_TICKS and on_measuring is not None:
                on_measuring()
            t0 = clock()
            server._send_frame()
            t1 = clock()
            frame = pilot.sim.poll_frame(0.1, drain=False)  # as the lockstep loop polls
            t2 = clock()
            control = pilot.core.control(frame, pilot.sim.gps)
            t3 = clock()
            pilot.sim.send(frame.time_usec, control.command, pilot.core.armed)
            t4 = clock()
            if not server._receive(1.0):
                raise RuntimeError(f"tick {tick}: the command did not reach the simulator")
            t5 = clock()
            server._step()
            t6 = clock()
            pilot._after_tick(control, frame.state.time_s)
            t7 = clock()
            if tick >= WARM_UP_TICKS:
                for stage, start, end in zip(STAGES, (t0, t1, t2, t3, t4, t5, t6), (t1, t2, t3, t4, t5, t6, t7)):
                    totals[stage] += end - start
    finally:
        pilot.close()
        server.close()
    if pilot.core.controller != "policy":
        raise RuntimeError(f"the policy was not flying at the end: {pilot.core.controller} ({pilot.core.reason})")
    return {stage: total / ticks * 1e6 for stage, total in totals.items()}


def mj_step_us(vehicle: str, calls: int = 5000) -> tuple[float, int]:
    """CPU microseconds of `mujoco.mj_step` for one control period in the air, and its substeps."""
    world = SimWorld(load_vehicle(vehicle))
    model = world.vehicle.model
    data = mujoco.MjData(model)
    data.qpos[2] = 2.0   # in the air, as in the hover
    substeps = world._substeps
    start = time.thread_time()
    for _ in range(calls):
        mujoco.mj_step(model, data, nstep=substeps)
    return (time.thread_time() - start) / calls * 1e6, substeps


def floors(vehicle: str, calls: int = 5000) -> dict[str, float]:
    """Microseconds of the work no Python around it can avoid."""
    from autopilot.control.policy import load_actor, shipped_policy

    params = load_vehicle(vehicle)
    mj, substeps = mj_step_us(vehicle, calls)
    actor = load_actor(shipped_policy(params.kind))
    obs = np.zeros(actor.inv_scale.shape, dtype=np.float64) if hasattr(actor, "inv_scale") else None
    policy = float("nan")
    if obs is not None:
        start = time.thread_time()
        for _ in range(calls):
            actor(obs)
        policy = (time.thread_time() - start) / calls * 1e6
    mav = new_mavlink(1, 1)
    ping = mav.hil_actuator_controls_encode(0, [0.5] * 16, 128, 1)
    start = time.thread_time()
    for _ in range(calls):
        mav.parse_buffer(ping.pack(mav))
    pymavlink = (time.thread_time() - start) / calls * 1e6
    return {f"mj_step x {substeps} (one control period)": mj, "policy forward": policy,
            "pymavlink pack + parse, one message": pymavlink}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="tiltrotor", choices=["quadcopter", "tiltrotor"])
    parser.add_argument("--estimator", default="truth", choices=["truth", "sensors"])
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-log", action="store_true", help="fly without the MCAP log")
    args = parser.parse_args(argv)
    runs = []
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(args.repeats):
            runs.append(fly(args.vehicle, args.estimator, args.ticks, not args.no_log, Path(folder)))
    floor = [floors(args.vehicle) for _ in range(args.repeats)]
    print(f"{args.vehicle}, estimator {args.estimator}, log {'off' if args.no_log else 'on'}: "
          f"us per tick, medians of {args.repeats} runs of {args.ticks} ticks")
    median = {stage: statistics.median(run[stage] for run in runs) for stage in STAGES}
    for stage in STAGES:
        print(f"  {stage:<38} {median[stage]:8.1f}")
    critical = statistics.median(sum(run[s] for s in CRITICAL) for run in runs)
    whole = statistics.median(sum(run.values()) for run in runs)
    print(f"  {'critical path (all but the last)':<38} {critical:8.1f}   -> at most {1e6 / critical:,.0f} ticks/s")
    print(f"  {'all stages':<38} {whole:8.1f}")
    print("floors:")
    for name in floor[0]:
        print(f"  {name:<38} {statistics.median(f[name] for f in floor):8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
