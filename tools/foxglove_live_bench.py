"""The live view's cost per tick and its stream rate: lockstep hovers (sitl + autopilot, log on)
without --foxglove, with it and no client, and with the official client (node,
tests/foxglove_client) subscribed to every channel before the first frame; runs interleaved,
medians printed. With --baseline-rev REV the same tree at a git revision flies too (exported
with `git archive`), e.g. the commit before the log's writer moved to foxglove-sdk's MCAP writer.

    .venv/bin/python tools/foxglove_live_bench.py [--repeats 5] [--seconds 20] [--baseline-rev REV]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLIENT = ROOT / "tests" / "foxglove_client"
FLIGHT_TOPICS = ("/tick", "/pose", "/tf")  # written only once frames flow: the rate and the loss are counted on these


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_hello(sim: socket.socket, pilot: subprocess.Popen) -> None:
    """Until the autopilot, started and in its loop, says hello to the simulator that is not there yet."""
    sim.settimeout(60)
    sim.recvfrom(4096)
    sim.close()


def hover(tree: Path, folder: Path, vehicle: str, seconds: float, live: bool, client: bool) -> dict:
    """One lockstep hover flown from `tree`: the autopilot's ticks/s and, with a client, what the client received."""
    live_port = free_port(socket.SOCK_STREAM)
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sim.bind(("127.0.0.1", 0))
    sim_port = sim.getsockname()[1]
    folder.mkdir(parents=True, exist_ok=True)
    summary = folder / "autopilot.json"
    flags = ["--foxglove", str(live_port)] if live else []
    output = open(folder / "autopilot.out", "w+")
    pilot = subprocess.Popen([sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--sim-port", str(sim_port),
                              "--hover", "0", "0", "2", "--timeout", "2", "--gcs-bind", "127.0.0.1:0",
                              "--gcs-target", f"127.0.0.1:{free_port()}", "--state-dir", str(folder / "state"),
                              "--log", str(folder / "flight.mcap"), "--summary", str(summary), "--estimator", "truth", *flags],
                             cwd=tree, stdout=output, stderr=subprocess.STDOUT, text=True)
    subscriber = None
    if client:
        subscriber = subprocess.Popen(["node", str(CLIENT / "subscribe.mjs"), "--url", f"ws://127.0.0.1:{live_port}",
                                       "--connect-timeout", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if subscriber.stderr.readline().strip() != "subscribed":
            raise RuntimeError(f"the Foxglove client did not subscribe: {subscriber.communicate()}")
    wait_for_hello(sim, pilot)
    sitl = subprocess.run([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(sim_port),
                           "--duration", str(seconds)], cwd=tree, capture_output=True, text=True, timeout=seconds * 10 + 60)
    if pilot.wait(timeout=120) != 0 or sitl.returncode != 0:
        output.seek(0)
        raise RuntimeError(f"a flight failed:\n{output.read()}\n{sitl.stdout}{sitl.stderr}")
    flown = json.loads(summary.read_text())
    result = {"ticks_per_s": flown["ticks_per_s"]}
    if subscriber is not None:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        report = json.loads(subscriber.communicate(timeout=60)[0])
        after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the client alone was reaped in between
        client_cpu_s = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        from vectorpilot.flight_log import load_log

        log = load_log(folder / "flight.mcap", set(FLIGHT_TOPICS))
        topics = [report["topics"][topic] for topic in FLIGHT_TOPICS]  # the others come before the first frame, or after
        span = max(t["last_s"] for t in topics) - min(t["first_s"] for t in topics)
        # the client subscribed before the first frame, so every message of the flight's own channels is due to it
        logged = sum(len(log.topic(topic)) for topic in FLIGHT_TOPICS)
        lost = logged - sum(report["topics"][topic]["count"] for topic in FLIGHT_TOPICS)
        result.update(messages_per_s=sum(t["count"] for t in topics) / span, bytes_per_s=sum(t["bytes"] for t in topics) / span,
                      lost=lost, logged=logged, client_cpu=client_cpu_s / (flown["ticks"] / flown["ticks_per_s"]))
    return result


def start_client(port: int, *arguments: str) -> subprocess.Popen:
    client = subprocess.Popen(["node", str(CLIENT / "subscribe.mjs"), "--url", f"ws://127.0.0.1:{port}", *arguments],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if client.stderr.readline().strip() != "subscribed":
        raise RuntimeError(f"the Foxglove client did not subscribe: {client.communicate()}")
    return client


def tick_cost_us(writer, records: list[dict], path: Path, live: bool, client: bool) -> float:
    """Microseconds per `FlightLog.tick()` of `writer` (a log_writer module) over a flight's records."""
    from autopilot.live_view import LiveView

    log = writer.FlightLog(path, {"bench": "tick cost"})
    server = LiveView(log.context, 0) if live else None
    subscriber = None
    if client:
        subscriber = start_client(server.port, "--idle", "1")
        while server.subscribers["/tick"] == 0:
            time.sleep(0.01)
    started = time.perf_counter()
    for record in records:
        log.tick(record)
    per_call_us = (time.perf_counter() - started) / len(records) * 1e6
    if subscriber is not None:
        subscriber.communicate(timeout=60)
    if server is not None:
        server.close()
    log.close()
    return per_call_us


def export(revision: str, into: Path) -> Path:
    """The project's tree at `revision`, for a baseline flown beside this one."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def tick_costs(cases: dict, scratch: Path, args) -> dict[str, float]:
    """The logging work of a tick alone, for each case: the writer at the baseline revision (if any) and this one."""
    import importlib.util

    import autopilot.log_writer as writer
    from vectorpilot.flight_log import load_log

    hover(ROOT, scratch / "records", args.vehicle, args.seconds, False, False)
    records = load_log(scratch / "records" / "flight.mcap", {"/tick"}).topic("/tick")
    writers = {}
    for name, (tree, live, client) in cases.items():
        if tree == ROOT:
            writers[name] = (writer, live, client)
        else:
            spec = importlib.util.spec_from_file_location("baseline_log_writer", tree / "autopilot" / "log_writer.py")
            baseline = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(baseline)
            writers[name] = (baseline, False, False)
    costs = {name: [] for name in writers}
    for repeat in range(args.repeats):
        for name, (module, live, client) in writers.items():
            costs[name].append(tick_cost_us(module, records, scratch / f"cost-{repeat}.mcap", live, client))
    return {name: statistics.median(values) for name, values in costs.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per flight (default 20)")
    parser.add_argument("--vehicle", default="tiltrotor")
    parser.add_argument("--baseline-rev", metavar="REV", help="also fly the tree at this git revision (log on, no live view)")
    args = parser.parse_args()
    if shutil.which("node") is None or not (CLIENT / "node_modules").is_dir():
        print(f"foxglove_live_bench: needs node and `npm ci --prefix {CLIENT}` (make install)", file=sys.stderr)
        return 2
    cases = {"log only": (ROOT, False, False), "log + --foxglove, no client": (ROOT, True, False),
             "log + --foxglove, 1 client on every channel": (ROOT, True, True)}
    with tempfile.TemporaryDirectory(prefix="vp-foxglove-bench-") as scratch:
        scratch = Path(scratch)
        if args.baseline_rev:
            (scratch / "baseline").mkdir()
            tree = export(args.baseline_rev, scratch / "baseline")
            cases = {f"log only, at {args.baseline_rev}": (tree, False, False), **cases}
        runs = {name: [] for name in cases}
        costs = tick_costs(cases, scratch, args)
        for repeat in range(args.repeats):
            for name, (tree, live, client) in cases.items():
                runs[name].append(hover(tree, scratch / f"{repeat}-{len(runs[name])}-{live}{client}", args.vehicle,
                                        args.seconds, live, client))
    print(f"FlightLog.tick() in this process, records of a {args.seconds:g} s hover, median us per call over {args.repeats} "
          f"passes (pose and tf at 25 Hz included)")
    for name, per_call in costs.items():
        print(f"  {name:<44} {per_call:>6.1f}")
    print(f"{args.vehicle}, lockstep, {args.seconds:g} s simulated per flight, flight log on; medians of {args.repeats} "
          f"interleaved runs")
    first = next(iter(runs.values()))
    print(f"{'':<46} {'ticks/s':>8} {'vs first':>8} {'wall us/tick':>12} {'msgs/s to client':>17} {'MB/s':>6} "
          f"{'client cpu':>10} {'lost':>5} (of /tick, /pose, /tf)")
    for name, results in runs.items():
        ticks = statistics.median(r["ticks_per_s"] for r in results)
        ratio = statistics.median(r["ticks_per_s"] / b["ticks_per_s"] for r, b in zip(results, first))
        extra_us = statistics.median(1e6 / r["ticks_per_s"] - 1e6 / b["ticks_per_s"] for r, b in zip(results, first))
        line = f"{name:<46} {ticks:>8,.0f} {ratio:>8.0%} {extra_us:>+12.1f}"
        if "messages_per_s" in results[0]:
            line += (f" {statistics.median(r['messages_per_s'] for r in results):>17,.0f}"
                     f" {statistics.median(r['bytes_per_s'] for r in results) / 1e6:>6.2f}"
                     f" {statistics.median(r['client_cpu'] for r in results):>10.0%}"
                     f" {sum(r['lost'] for r in results):>5} of {sum(r['logged'] for r in results):,}")
        print(line)
    print("'vs first' and 'wall us/tick': medians over the repeats of each run's ratio to, and wall time per tick beyond, "
          "the first case's run beside it; 'client cpu': the node client's CPU time over the flight's wall time "
          "(this machine has 2 cores, and the simulator and the autopilot each keep one busy in lockstep)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
