"""`vectorpilot bench env`: environment steps per second beside raw `mujoco.mj_step`;
`vectorpilot bench inference`: the actor's batch-1 latency in numpy beside onnxruntime and eager torch;
`vectorpilot bench lockstep`: sitl + autopilot processes in lockstep, logging on, ticks per
second beside a bare pymavlink UDP ping-pong between two processes, measured just before and after each flight;
`vectorpilot bench realtime`: both processes in real time at 100 Hz, missed ticks and frame
lateness beside a bare sleep loop's lateness, measured at the same time;
`vectorpilot bench replay [--log LOG]`: reading and summarising a flight log (by default a
freshly recorded 10-minute hover) beside the mcap library's raw read of the same file, and
writing it as a PX4 ULog (`replay --ulog`) beside reading the topics it is made from;
`vectorpilot bench flights`: the bundled missions flown over a grid of conditions, PID beside
the policy (`vectorpilot_cli.flight_bench`).

Each repeat measures, back to back on the same compiled model (contacts and sensors
off, as the learning task has them): raw `mj_step` in a tight loop with random commands,
the single environment, and the vectorised environment, all with random actions
(episodes end and reset as they do early in training). Medians over repeats, since
this machine is shared and noisy; the ratio is taken per repeat, then its median.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vectorpilot.vehicle import VEHICLES

if TYPE_CHECKING:  # read only once a flight has run: `bench env` and `--help` load no process package
    from autopilot.summary import AutopilotSummary
    from sitl.summary import SimSummary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from vectorpilot_cli import flight_bench

    parser.add_argument("what", choices=["env", "inference", "lockstep", "realtime", "replay", "fuzz", "load", "flights"],
                        help="what to measure")
    parser.add_argument("--rate", type=float, default=10_000.0, help="load: the flooding ground station's messages/s")
    parser.add_argument("--frames", type=int, default=1_000_000, help="fuzz: hostile datagrams to fire (default 1,000,000)")
    parser.add_argument("--log", help="replay: the flight log to read (default: record a 10-minute hover first)")
    parser.add_argument("--repeats", type=int, help="measurements per figure; the median is printed (default 5; "
                        "replay 3; load 3 pairs of runs, each printed)")
    parser.add_argument("--seconds", type=float, help="length of each measurement (env 1 s of wall time, "
                        "lockstep 20 s simulated, realtime 300 s)")
    parser.add_argument("--num-envs", type=int, default=64, help="vehicles in the vectorised environment")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N", help="realtime, load: run both processes SCHED_FIFO at N")
    parser.add_argument("--vehicle", choices=VEHICLES, action="append", help="measure only this vehicle (repeatable)")
    flight_bench.add_arguments(parser)


def _rate(step, seconds: float, per_call: int) -> float:
    calls = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(50):
            step()
        calls += 50
        now = time.perf_counter()
        if now >= deadline:
            return calls * per_call / (now - start)


def measure_env(vehicle: str, num_envs: int, seconds: float) -> dict[str, float]:
    import mujoco

    from learn.envs import HoverEnv, HoverVecEnv

    vec = HoverVecEnv(num_envs, vehicle)
    vec.reset(seed=0)
    model = vec.vehicles.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    ctrl = rng.uniform(low, high, (1024, model.nu))
    counter = [0]

    def raw_step():
        k = counter[0] = (counter[0] + 1) & 1023
        data.ctrl[:] = ctrl[k]
        if k == 0:
            mujoco.mj_resetDataKeyframe(model, data, 0)
        mujoco.mj_step(model, data)

    single = HoverEnv(vehicle)
    single.reset(seed=0)
    single_actions = rng.uniform(-1, 1, (1024, vec.params.n_actuators))
    vec_actions = rng.uniform(-1, 1, (64, num_envs, vec.params.n_actuators))

    def single_step():
        k = counter[0] = (counter[0] + 1) & 1023
        single.step(single_actions[k])

    def vec_step():
        k = counter[0] = (counter[0] + 1) & 63
        vec.step(vec_actions[k])

    return {"raw": _rate(raw_step, seconds, 1), "single": _rate(single_step, seconds, 1),
            "vector": _rate(vec_step, seconds, num_envs)}


def measure_inference(vehicle: str, calls: int = 20000) -> dict[str, np.ndarray]:
    """Per-call latency (s) of the shipped actor at batch 1: numpy (the autopilot's fast path),
    onnxruntime (the same policy exported as ONNX, one thread) and eager torch (one thread)."""
    import tempfile

    import torch

    from autopilot.control.policy import NumpyActor, load_actor, shipped_policy
    from learn.onnx_export import export_onnx
    from learn.tflite_export import torch_actor

    runtime = NumpyActor.load(shipped_policy(vehicle))
    with tempfile.TemporaryDirectory() as folder:
        onnx_actor = load_actor(export_onnx(shipped_policy(vehicle), Path(folder) / f"{vehicle}.onnx")[0])
    actor = torch_actor(runtime)
    torch.set_num_threads(1)
    obs = np.random.default_rng(0).normal(size=(calls, runtime.obs_dim))
    out = {}
    for name, fn in (("numpy", runtime), ("onnxruntime", onnx_actor),
                     ("torch", lambda o: actor(torch.as_tensor(o, dtype=torch.float32)).numpy())):
        times = np.empty(calls)
        with torch.inference_mode():
            for i in range(calls):
                start = time.perf_counter()
                fn(obs[i])
                times[i] = time.perf_counter() - start
        out[name] = times[calls // 10:]
    return out


def _echo(port: int) -> None:
    """The far end of the ping-pong: answer every MAVLink message with itself, until a stop message."""
    import socket

    from vectorpilot.simlink import new_mavlink

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    mav = new_mavlink(2, 1)
    while True:
        data, sender = sock.recvfrom(65535)
        for msg in mav.parse_buffer(data) or []:
            if msg.get_type() == "HIL_ACTUATOR_CONTROLS" and msg.flags == 2:
                return
            sock.sendto(msg.pack(mav), sender)


def measure_ping_pong(seconds: float) -> float:
    """Exchanges per second of one HIL_ACTUATOR_CONTROLS between two processes over loopback UDP."""
    import multiprocessing
    import socket

    from vectorpilot_cli.harness import free_port
    from vectorpilot.simlink import new_mavlink

    port = free_port()
    echo = multiprocessing.get_context("spawn").Process(target=_echo, args=(port,))
    echo.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(5.0)
    mav = new_mavlink(1, 1)
    ping = mav.hil_actuator_controls_encode(0, [0.5] * 16, 128, 1)
    for _ in range(50):  # until the echo process is up
        sock.sendto(ping.pack(mav), ("127.0.0.1", port))
        try:
            sock.settimeout(0.2)
            sock.recvfrom(65535)
            break
        except socket.timeout:
            continue
    sock.settimeout(5.0)
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        sock.sendto(ping.pack(mav), ("127.0.0.1", port))
        mav.parse_buffer(sock.recvfrom(65535)[0])
        count += 1
    rate = count / (time.perf_counter() - start)
    sock.sendto(mav.hil_actuator_controls_encode(0, [0.0] * 16, 0, 2).pack(mav), ("127.0.0.1", port))
    echo.join(timeout=5)
    return rate


def _realtime_flags(rt_priority: int) -> list[str]:
    """sitl's and autopilot's flags for a real-time run, with SCHED_FIFO when asked."""
    return ["--realtime", *(["--rt-priority", str(rt_priority)] if rt_priority else [])]


SITL_SUMMARY, AUTOPILOT_SUMMARY = "sitl_summary.json", "autopilot_summary.json"  # in a flight's folder


@dataclasses.dataclass
class BenchFlight:
    """A benchmark flight once both processes stopped: the summaries they wrote as JSON, and the
    autopilot's printed output to show when something went wrong."""

    autopilot: AutopilotSummary
    sitl: SimSummary
    returncode: int          # the autopilot process's exit status
    output: str


def read_summaries(autopilot_path: Path, sitl_path: Path, output: str) -> tuple[AutopilotSummary, SimSummary]:
    """The two processes' JSON summaries; a missing one means a process died before its exit."""
    from autopilot.summary import AutopilotSummary
    from sitl.summary import SimSummary

    for path in (autopilot_path, sitl_path):
        if not path.is_file():
            raise RuntimeError(f"no summary at {path}: a process stopped before writing it\n{output}")
    return AutopilotSummary.read(autopilot_path), SimSummary.read(sitl_path)


def _hover_processes(vehicle: str, simulated_s: float, realtime: bool, folder, ground_port: int = 0,
                     log: bool = True, rt_priority: int = 0):
    """sitl and an autopilot that arms and hovers at (0, 0, 2), output piped, summaries written in `folder`;
    on the truth, as the figures the benchmarks are compared with were measured."""
    import subprocess
    import sys

    from vectorpilot_cli.harness import free_port

    port, folder = free_port(), Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    mode = _realtime_flags(rt_priority) if realtime else []
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(port),
                             "--duration", str(simulated_s), "--summary", str(folder / SITL_SUMMARY), *mode],
                            stdout=subprocess.PIPE, text=True)
    logging = ["--log", str(folder / "bench.mcap")] if log else []
    pilot = subprocess.Popen([sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--sim-port", str(port),
                              "--hover", "0", "0", "2", "--timeout", "2", "--estimator", "truth",
                              "--gcs-bind", f"127.0.0.1:{ground_port}",
                              "--gcs-target", f"127.0.0.1:{free_port()}", "--state-dir", str(folder),
                              "--summary", str(folder / AUTOPILOT_SUMMARY), *logging, *mode],
                             stdout=subprocess.PIPE, text=True)
    return sitl, pilot


def _finish(sitl, pilot, folder, timeout_s: float) -> BenchFlight:
    """The flight once both processes have ended."""
    pilot_out, _ = pilot.communicate(timeout=timeout_s)
    sitl_out, _ = sitl.communicate(timeout=60)
    summaries = read_summaries(Path(folder) / AUTOPILOT_SUMMARY, Path(folder) / SITL_SUMMARY, pilot_out + sitl_out)
    return BenchFlight(*summaries, pilot.returncode, pilot_out)


def _pair(vehicle: str, simulated_s: float, realtime: bool, folder, rt_priority: int = 0) -> BenchFlight:
    """Run sitl and a hovering autopilot (logging on) for `simulated_s`."""
    return _finish(*_hover_processes(vehicle, simulated_s, realtime, folder, rt_priority=rt_priority), folder,
                   simulated_s * 2 + 120)


def measure_lockstep(vehicle: str, simulated_s: float) -> float:
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        flight = _pair(vehicle, simulated_s, False, Path(folder))
    if flight.autopilot.ticks_per_s is None:
        raise RuntimeError(f"the autopilot flew too few ticks to have a rate:\n{flight.output}")
    return flight.autopilot.ticks_per_s


def _bracketed_lockstep(vehicle: str, simulated_s: float) -> tuple[float, float]:
    """One lockstep flight's ticks/s and the ping-pong's exchanges/s around it: the mean of a
    ping-pong just before the flight and one just after, so that a shared machine's drift
    during the flight falls on the baseline too."""
    before = measure_ping_pong(1.0)
    ticks = measure_lockstep(vehicle, simulated_s)
    return ticks, (before + measure_ping_pong(1.0)) / 2


def _p50_p99_max(durations: dict) -> tuple[float, float, float]:
    """A duration summary's three figures in ms; nan when nothing was measured."""
    if not durations["count"]:
        return (float("nan"),) * 3
    return durations["p50_ms"], durations["p99_ms"], durations["max_ms"]


def control_timing(autopilot: AutopilotSummary, sitl: SimSummary) -> dict:
    """Both processes' view of a real-time run: the simulator's late frames, how late it sent its
    frames, how long answers took to arrive; the autopilot's missed ticks and its frame-to-command time."""
    return {"late_frames": sitl.late_frames, "late_log": sitl.late_log,
            "send_lateness_ms": _p50_p99_max(sitl.lateness), "answer_ms": _p50_p99_max(sitl.answer_delay),
            "missed_ticks": autopilot.control.missed, "passed_over": autopilot.control.passed_over,
            "response_ms": _p50_p99_max(autopilot.control.frame_to_command),
            "missed_at": autopilot.control.missed_at_monotonic_s}


def describe_late_frames(late_log: list[dict], shown: int = 10) -> str:
    """The first late frames: when, how late the simulator sent them, and when (if ever) the answer came."""
    text = ", ".join(f"{late['time_s']:.2f} s (sent {late['sent_late_s'] * 1e3:+.1f} ms, "
                     + (f"answer after {late['answer_after_s'] * 1e3:.1f} ms)" if late["answer_after_s"] is not None
                        else "no answer)")
                     for late in late_log[:shown])
    return text + (" ..." if len(late_log) > shown else "")


_SLEEP_PROBE = """
import json, signal, time
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
period, late, stalls, start, tick = 0.01, [], [], time.monotonic(), 0
while not stop:
    tick += 1
    due = start + tick * period
    if due > time.monotonic():
        time.sleep(due - time.monotonic())
    woke = time.monotonic()
    late.append(woke - due)
    if woke - due > STALL_S:
        stalls.append((due, woke))
    tick = max(tick, int((woke - start) / period))
print(json.dumps({"late": late, "stalls": stalls}))
"""
STALL_S = 0.003  # a bare sleep loop this late: the machine, not the program, stalled


class SleepProbe:
    """A bare 100 Hz sleep loop in its own process, beside a measurement: how late it woke,
    and when it stalled (monotonic times, comparable across processes)."""

    def __enter__(self):
        import subprocess
        import sys

        self.process = subprocess.Popen([sys.executable, "-c", _SLEEP_PROBE.replace("STALL_S", repr(STALL_S))],
                                        stdout=subprocess.PIPE, text=True)
        return self

    def __exit__(self, *exc) -> None:
        import json

        self.process.terminate()
        found = json.loads(self.process.communicate(timeout=30)[0])
        self.late_ms = np.array(found["late"]) * 1e3
        self.stalls = [tuple(stall) for stall in found["stalls"]]

    def describe(self) -> str:
        return (f"p50 {np.percentile(self.late_ms, 50):.3f} ms  p99 {np.percentile(self.late_ms, 99):.3f} ms  "
                f"max {self.late_ms.max():.3f} ms")

    def explains(self, moments: list[float], margin_s: float = 0.01) -> int:
        """How many of `moments` (monotonic) fall within `margin_s` of one of the probe's stalls."""
        return sum(any(due - margin_s <= t <= woke + margin_s for due, woke in self.stalls) for t in moments)


def run_realtime(vehicle: str, seconds: float, rt_priority: int = 0) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as folder, SleepProbe() as probe:
        flight = _pair(vehicle, seconds, True, Path(folder), rt_priority)
    pilot = flight.autopilot
    timing = control_timing(pilot, flight.sitl)
    print(f"real time at 100 Hz for {seconds:g} s, {vehicle}, logging on"
          + (f", SCHED_FIFO {rt_priority} asked" if rt_priority else ""))
    for note in pilot.notes:
        if note.startswith("scheduling: "):
            print(f"  autopilot {note}")
    print(f"  autopilot: {pilot.ticks} ticks, {timing['missed_ticks']} missed "
          f"({timing['passed_over']} frames passed over; {probe.explains(timing['missed_at'])} of them while the bare "
          f"sleep loop stalled too); policy deadline misses {pilot.deadline_misses}")
    print(f"  sitl: {timing['late_frames']} frames whose answer arrived after the next frame was due")
    for label, key in (("frame arrived to command sent (autopilot)", "response_ms"),
                       ("frame sent to answer arrived (sitl)", "answer_ms"), ("frame send lateness (sitl)", "send_lateness_ms")):
        p50, p99, top = timing[key]
        print(f"  {label:<42} p50 {p50:.3f} ms  p99 {p99:.3f} ms  max {top:.3f} ms")
    if timing["late_log"]:
        print(f"  late frames at simulated t = {describe_late_frames(timing['late_log'])}")
    print(f"  {'bare sleep loop (same time, own process)':<42} {probe.describe()}; "
          f"{len(probe.stalls)} stalls over {STALL_S * 1e3:g} ms")


def run_replay(log: str | None, seconds: float, repeats: int) -> None:
    import tempfile

    from mcap.reader import make_reader

    from vectorpilot.flight_log import SUMMARY_TOPICS, load_log
    from replay.summary import format_summary, summarise
    from replay.ulog import TOPICS as ULOG_TOPICS, write_ulog

    with tempfile.TemporaryDirectory() as folder:
        if log is None:
            print(f"recording a {seconds:g} s hover (lockstep, log on) ...", flush=True)
            _pair("tiltrotor", seconds, False, Path(folder))
            log = str(Path(folder) / "bench.mcap")
        raw, ours, whole, ulog_read, ulog_write = [], [], [], [], []
        for _ in range(repeats):
            start = time.perf_counter()
            full = load_log(log, ULOG_TOPICS)
            ulog_read.append(time.perf_counter() - start)
            start = time.perf_counter()
            ulog = write_ulog(full, Path(folder) / "bench.ulg")
            ulog_write.append(time.perf_counter() - start)
            del full
            start = time.perf_counter()
            with open(log, "rb") as handle:
                count = sum(1 for _ in make_reader(handle).iter_messages())
            raw.append(count / (time.perf_counter() - start))
            start = time.perf_counter()
            record = load_log(log, SUMMARY_TOPICS)
            format_summary(summarise(record))
            elapsed = time.perf_counter() - start
            ours.append(record.total / elapsed)
            whole.append(elapsed)
        size = Path(log).stat().st_size / 1e6
        ticks = len(record.topic("/tick"))
    print(f"flight log: {count:,} messages ({ticks:,} ticks = {ticks / 100:.0f} s of flight), {size:.1f} MB; medians of {repeats}")
    print(f"  mcap raw read (no decoding)         {statistics.median(raw):>10,.0f} messages/s")
    print(f"  read + summary (`vectorpilot replay`) {statistics.median(ours):>8,.0f} messages/s  "
          f"({statistics.median(whole):.2f} s for the whole flight's summary)")
    print(f"  ULog write (`replay --ulog`)        {statistics.median(ulog_write):>10.2f} s, {ulog.bytes / 1e6:.1f} MB "
          f"({len(ulog.samples)} topics); beside reading its topics from the MCAP {statistics.median(ulog_read):.2f} s")


def fuzz_flight(frames: int, realtime: bool, seconds: float, folder, seed: int = 0) -> dict:
    """Hover with sitl and autopilot while `frames` hostile datagrams hit the ground link."""
    import socket

    from vectorpilot_cli.harness import free_port
    from vectorpilot.fuzz import Fuzzer

    ground_port = free_port()
    sitl, pilot = _hover_processes("tiltrotor", seconds, realtime, folder, ground_port, log=False)
    fuzzer, sock = Fuzzer(seed), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    time.sleep(1.0)
    start = time.perf_counter()
    for _ in range(frames):
        sock.sendto(fuzzer.datagram(), ("127.0.0.1", ground_port))
    fired_s = time.perf_counter() - start
    flight = _finish(sitl, pilot, folder, seconds * 3 + 300)
    summary, ground = flight.autopilot, flight.autopilot.ground
    return {"returncode": flight.returncode, "fired": fuzzer.sent, "fired_s": fired_s, "ticks": summary.ticks,
            "error_cm": summary.hover_error_m * 100 if summary.hover_error_m is not None else None,
            "received": ground.received, "malformed": ground.malformed, "incomplete": ground.incomplete,
            "shed": ground.shed, **control_timing(summary, flight.sitl), "pilot": flight.output,
            "final_position": summary.final_position_m}


def _cpu_seconds(pid: int) -> float:
    """CPU time (user + system) a running process has used, from /proc (Linux); nan elsewhere."""
    import os

    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _flood(port: int, rate_hz: float, stop, counts: dict) -> None:
    """A ground station gone wild: valid requests at `rate_hz` to the autopilot it hears on `port`."""
    import socket

    from vectorpilot.simlink import new_mavlink
    from vectorpilot.simlink_codec import parse_datagram

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(5.0)
    mav = new_mavlink(200, 190)
    autopilot = sock.recvfrom(65535)[1]  # its first telemetry says where it is
    sock.setblocking(False)
    requests = [mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1), mav.mission_request_list_encode(1, 1, 0),
                mav.heartbeat_encode(6, 8, 0, 0, 4),
                mav.command_long_encode(1, 1, 512, 0, 33, 0, 0, 0, 0, 0, 0)]  # REQUEST_MESSAGE GLOBAL_POSITION_INT
    start, sent = time.perf_counter(), 0
    while not stop.is_set():
        due = start + sent / rate_hz
        if time.perf_counter() < due:
            time.sleep(max(0.0, min(0.001, due - time.perf_counter())))
            continue
        sock.sendto(requests[sent % len(requests)].pack(mav), autopilot)
        sent += 1
        try:
            while True:
                for msg in parse_datagram(mav, sock.recvfrom(65535)[0]):
                    counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
        except (BlockingIOError, ConnectionRefusedError):
            pass
    counts["_sent"] = sent
    counts["_seconds"] = time.perf_counter() - start


def load_flight(rate_hz: float, folder, rt_priority: int = 0) -> dict:
    """The square mission in real time, with or without a flooding ground station beside the real one."""
    import threading

    from vectorpilot_cli.harness import free_port, launch
    from vectorpilot.ground_station import GroundStation
    from vectorpilot.missionfile import find_mission, load_mission

    flood_port = free_port()
    mission = load_mission(find_mission("square")).items
    realtime = _realtime_flags(rt_priority)
    with SleepProbe() as probe:
        processes = launch(Path(folder), "quadcopter", sitl_args=realtime, autopilot_args=realtime,
                           extra_gcs_ports=[flood_port])
        stop, counts = threading.Event(), {}
        flooder = threading.Thread(target=_flood, args=(flood_port, rate_hz, stop, counts)) if rate_hz else None
        completed, started, telemetry = False, time.monotonic(), 0
        try:
            link = GroundStation(f"udpin:127.0.0.1:{processes.gcs_port}")
            if flooder:
                flooder.start()
            link.wait_armable()
            link.upload(mission)
            link.arm()
            link.start_mission()
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                msg = link.recv(None, 1.0)
                if msg is None:
                    continue
                telemetry += 1
                if msg.get_type() == "MISSION_ITEM_REACHED" and msg.seq == len(mission) - 1:
                    completed = True
                    break
        finally:
            stop.set()
            if flooder:
                flooder.join()
            autopilot_cpu_s = _cpu_seconds(processes.autopilot.pid)
            processes.stop(simulator_first=True)
    output = (Path(folder) / "autopilot.log").read_text() + (Path(folder) / "sitl.log").read_text()
    pilot, sitl = read_summaries(processes.autopilot_summary, processes.sitl_summary, output)
    timing = control_timing(pilot, sitl)
    return {"completed": completed, "seconds": time.monotonic() - started, "telemetry": telemetry, **timing,
            "frames": sitl.frames_sent, "flood": counts, "autopilot_cpu_s": autopilot_cpu_s,
            "probe_max_ms": float(probe.late_ms.max()), "explained": probe.explains(timing["missed_at"])}


def run(args: argparse.Namespace) -> int:
    if args.what == "flights":
        from vectorpilot_cli import flight_bench

        return flight_bench.run(args)
    vehicles = args.vehicle or list(VEHICLES)
    args.repeats = args.repeats or {"replay": 3, "load": 3}.get(args.what, 5)
    if args.what == "load":
        import tempfile

        pairs = []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as quiet_dir, tempfile.TemporaryDirectory() as loud_dir:
                pairs.append((load_flight(0.0, quiet_dir, args.rt_priority), load_flight(args.rate, loud_dir, args.rt_priority)))
        sent = sum(loud["flood"].get("_sent", 0) for _, loud in pairs)
        seconds = sum(loud["flood"].get("_seconds", 1.0) for _, loud in pairs)
        answers = sum(v for _, loud in pairs for k, v in loud["flood"].items() if not k.startswith("_"))
        print(f"real-time square mission (quadcopter), unloaded and then beside a ground station flooding "
              f"{sent / seconds:,.0f} valid requests/s ({sent:,} in {seconds:.0f} s; it got {answers:,} answers); "
              f"{args.repeats} pairs of runs")
        print(f"{'':<9} {'completed':>9} {'frames':>6} {'missed ticks':>12} {'sitl late':>9} {'response p99/max ms':>19} "
              f"{'send late p99/max ms':>20} {'sleep-loop max ms':>17} {'autopilot cpu':>13} {'telemetry':>9}")
        for pair in pairs:
            for name, r in zip(("unloaded", "flooded"), pair):
                response, send = r["response_ms"], r["send_lateness_ms"]
                busy = r["autopilot_cpu_s"] / max(r["seconds"], 1e-9)
                print(f"{name:<9} {str(r['completed']):>9} {r['frames']:>6} {r['missed_ticks']:>12} {r['late_frames']:>9} "
                      f"{f'{response[1]:.2f} / {response[2]:.2f}':>19} {f'{send[1]:.2f} / {send[2]:.2f}':>20} "
                      f"{r['probe_max_ms']:>17.1f} {busy:>12.0%} {r['telemetry']:>9,}")
        for index, name in enumerate(("unloaded", "flooded")):
            runs = [pair[index] for pair in pairs]
            print(f"{name}: {sum(r['completed'] for r in runs)} of {len(runs)} missions completed; "
                  f"{sum(r['missed_ticks'] for r in runs)} ticks missed by the autopilot "
                  f"({sum(r['explained'] for r in runs)} while a bare sleep loop in its own process stalled too) and "
                  f"{sum(r['late_frames'] for r in runs)} frames answered late at sitl, of {sum(r['frames'] for r in runs):,}")
        return 0
    if args.what == "fuzz":
        import tempfile

        frames = args.frames
        with tempfile.TemporaryDirectory() as folder:
            result = fuzz_flight(frames, True, args.seconds or max(60.0, frames / 5000 + 20), folder)
        print(f"fuzz: {frames:,} hostile datagrams in {result['fired_s']:.1f} s at a real-time hovering autopilot (100 Hz)")
        for kind, count in result["fired"].items():
            print(f"  {kind:<28} {count:>10,}")
        print(f"  autopilot: exit {result['returncode']}, {result['received']:.0f} messages parsed (and refused or "
              f"ignored), {result['malformed']:.0f} malformed dropped, {result['incomplete']:.0f} datagrams without a "
              f"whole message, {result['shed']:.0f} shed (the sender was further ahead than the ground link serves)")
        print(f"  control: {result['ticks']:.0f} ticks, {result['missed_ticks']} missed by the autopilot, "
              f"{result['late_frames']} frames whose answer reached sitl late; hover error "
              f"at the end {result['error_cm']:.1f} cm")
        return 0
    if args.what == "replay":
        run_replay(args.log, args.seconds or 600.0, args.repeats)
        return 0
    if args.what == "lockstep":
        simulated = args.seconds or 20.0
        print(f"lockstep, both processes, logging on, {simulated:g} s simulated at 100 Hz per run; medians of {args.repeats}")
        print(f"{'vehicle':<12} {'ticks/s':>9} {'x real time':>12} {'ping-pong/s':>12} {'ticks/ping-pong':>16}")
        for vehicle in vehicles:
            runs = [_bracketed_lockstep(vehicle, simulated) for _ in range(args.repeats)]
            ticks = statistics.median(r[0] for r in runs)
            pong = statistics.median(r[1] for r in runs)
            ratio = statistics.median(r[0] / r[1] for r in runs)
            print(f"{vehicle:<12} {ticks:>9,.0f} {ticks / 100:>11.1f}x {pong:>12,.0f} {ratio:>15.0%}")
        return 0
    if args.what == "realtime":
        for vehicle in vehicles:
            run_realtime(vehicle, args.seconds or 300.0, args.rt_priority)
        return 0
    args.seconds = args.seconds or 1.0
    if args.what == "inference":
        print(f"actor inference at batch 1 (shipped policies, one thread), microseconds; medians of {args.repeats} "
              f"repeats of 18,000 timed calls; p99/numpy is taken per repeat")
        print(f"{'vehicle':<12} {'runtime':<12} {'p50':>7} {'p99':>7} {'max':>8} {'p99/numpy':>10}")
        for vehicle in vehicles:
            runs = [{name: times * 1e6 for name, times in measure_inference(vehicle).items()} for _ in range(args.repeats)]
            for name in runs[0]:
                p50 = statistics.median(np.percentile(r[name], 50) for r in runs)
                p99 = statistics.median(np.percentile(r[name], 99) for r in runs)
                ratio = statistics.median(np.percentile(r[name], 99) / np.percentile(r["numpy"], 99) for r in runs)
                top = statistics.median(r[name].max() for r in runs)
                print(f"{vehicle:<12} {name:<12} {p50:>7.1f} {p99:>7.1f} {top:>8.1f} {ratio:>9.2f}x")
        return 0
    print(f"environment steps/s, median of {args.repeats} x {args.seconds:g} s, observation and reward included; "
          f"vectorised N = {args.num_envs}")
    print(f"{'vehicle':<12} {'raw mj_step':>12} {'single env':>12} {'vector env':>12} {'vector/raw':>11} {'single/raw':>11}")
    for vehicle in vehicles:
        runs = [measure_env(vehicle, args.num_envs, args.seconds) for _ in range(args.repeats)]
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        vec_ratio = statistics.median(r["vector"] / r["raw"] for r in runs)
        single_ratio = statistics.median(r["single"] / r["raw"] for r in runs)
        print(f"{vehicle:<12} {med['raw']:>12,.0f} {med['single']:>12,.0f} {med['vector']:>12,.0f} "
              f"{vec_ratio:>10.0%} {single_ratio:>11.0%}")
    return 0
