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
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLIENT = ROOT / "tests" / "foxglove_client"


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def hover(tree: Path, folder: Path, vehicle: str, seconds: float, live: bool, client: bool) -> dict:
    """One lockstep hover flown from `tree`: the autopilot's ticks/s and, with a client, what it received."""
    sim_port, live_port = free_port(), free_port(socket.SOCK_STREAM)
    folder.mkdir(parents=True, exist_ok=True)
    summary = folder / "autopilot.json"
    flags = ["--foxglove", str(live_port)] if live else []
    pilot = subprocess.Popen([sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--sim-port", str(sim_port),
                              "--hover", "0", "0", "2", "--timeout", "2", "--gcs-bind", "127.0.0.1:0",
                              "--gcs-target", f"127.0.0.1:{free_port()}", "--state-dir", str(folder / "state"),
                              "--log", str(folder / "flight.mcap"), "--summary", str(summary), *flags],
                             cwd=tree, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    subscriber = None
    if client:
        subscriber = subprocess.Popen(["node", str(CLIENT / "subscribe.mjs"), "--url", f"ws://127.0.0.1:{live_port}",
                                       "--connect-timeout", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if subscriber.stderr.readline().strip() != "subscribed":
            raise RuntimeError(f"the Foxglove client did not subscribe: {subscriber.communicate()}")
    sitl = subprocess.run([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(sim_port),
                           "--duration", str(seconds)], cwd=tree, capture_output=True, text=True, timeout=seconds * 10 + 60)
    output, _ = pilot.communicate(timeout=120)
    if pilot.returncode != 0 or sitl.returncode != 0:
        raise RuntimeError(f"a flight failed:\n{output}\n{sitl.stdout}{sitl.stderr}")
    result = {"ticks_per_s": json.loads(summary.read_text())["ticks_per_s"]}
    if subscriber is not None:
        report = json.loads(subscriber.communicate(timeout=60)[0])
        from vectorpilot.flight_log import load_log

        logged = len(load_log(folder / "flight.mcap").messages)
        topics = report["topics"].values()
        received = sum(t["count"] for t in topics)
        span = max(t["last_s"] for t in topics if t["count"]) - min(t["first_s"] for t in topics if t["count"])
        result.update(messages_per_s=received / span, bytes_per_s=sum(t["bytes"] for t in topics) / span,
                      lost=logged - received, logged=logged)
    return result


def export(revision: str, into: Path) -> Path:
    """The project's tree at `revision`, for a baseline flown beside this one."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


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
        for repeat in range(args.repeats):
            for name, (tree, live, client) in cases.items():
                runs[name].append(hover(tree, scratch / f"{repeat}-{len(runs[name])}-{live}{client}", args.vehicle,
                                        args.seconds, live, client))
    print(f"{args.vehicle}, lockstep, {args.seconds:g} s simulated per flight, flight log on; medians of {args.repeats} "
          f"interleaved runs")
    first = next(iter(runs.values()))
    print(f"{'':<46} {'ticks/s':>8} {'vs first':>8} {'us/tick':>8} {'msgs/s to client':>17} {'MB/s':>6} {'lost':>5}")
    for name, results in runs.items():
        ticks = statistics.median(r["ticks_per_s"] for r in results)
        ratio = statistics.median(r["ticks_per_s"] / b["ticks_per_s"] for r, b in zip(results, first))
        extra_us = statistics.median(1e6 / r["ticks_per_s"] - 1e6 / b["ticks_per_s"] for r, b in zip(results, first))
        line = f"{name:<46} {ticks:>8,.0f} {ratio:>8.0%} {extra_us:>+8.1f}"
        if "messages_per_s" in results[0]:
            line += (f" {statistics.median(r['messages_per_s'] for r in results):>17,.0f}"
                     f" {statistics.median(r['bytes_per_s'] for r in results) / 1e6:>6.2f}"
                     f" {sum(r['lost'] for r in results):>5} of {sum(r['logged'] for r in results):,}")
        print(line)
    print("'vs first' and 'us/tick': medians over the repeats of each run's ratio to, and wall time per tick beyond, the "
          "first case's run beside it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
