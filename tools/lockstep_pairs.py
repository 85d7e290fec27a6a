"""Lockstep speed of two checkouts, alternating: is a change no slower? (Medians of pairs.)

    git worktree add /tmp/before <old commit>
    python tools/lockstep_pairs.py /tmp/before . --pairs 6 [--estimator sensors]
    python tools/lockstep_pairs.py . . --no-log-after       # what the flight log costs

Each run is sitl + autopilot in lockstep, logging on, a 20 s scripted hover, both processes
from the checkout named (PYTHONPATH), on the interpreter running this script; its speed is
the autopilot's "(N ticks/s)", which every version prints. Runs of the two checkouts
alternate, so the machine's drift falls on both alike.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from vectorpilot_cli.harness import end_simulator, free_port


def ticks_per_s(checkout: Path, vehicle: str, seconds: float, estimator: str = "truth", log: bool = True) -> float:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    port = free_port()
    with tempfile.TemporaryDirectory() as folder:
        sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(port), "--duration",
                                 str(seconds)], cwd=checkout, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            pilot = subprocess.run([sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--sim-port", str(port),
                                    "--hover", "0", "0", "1", "--timeout", "1", "--gcs-bind", "127.0.0.1:0", "--gcs-target",
                                    f"127.0.0.1:{free_port()}", "--state-dir", f"{folder}/state", "--estimator", estimator]
                                   + (["--log", f"{folder}/f.mcap"] if log else []),
                                   cwd=checkout, env=env, capture_output=True, text=True, timeout=seconds * 10 + 60)
        finally:
            end_simulator(sitl)
    found = re.search(r"\((\d+) ticks/s\)", pilot.stdout)
    if not found:
        raise SystemExit(f"{checkout}: the autopilot printed no rate:\n{pilot.stdout[-2000:]}{pilot.stderr[-2000:]}")
    return float(found.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--pairs", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    parser.add_argument("--vehicle", action="append", help="default both")
    parser.add_argument("--estimator", choices=["truth", "sensors"], default="truth",
                        help="truth (as `bench lockstep`) or sensors (as `vectorpilot fly` flies)")
    parser.add_argument("--no-log-after", action="store_true", help="the second checkout's runs without the flight log")
    args = parser.parse_args()
    for vehicle in args.vehicle or ["tiltrotor", "quadcopter"]:
        runs = {"before": [], "after": []}
        for _ in range(args.pairs):
            for name in runs:
                runs[name].append(ticks_per_s(getattr(args, name).resolve(), vehicle, args.seconds, args.estimator,
                                              log=not (name == "after" and args.no_log_after)))
        for name, rates in runs.items():
            print(f"{vehicle:<10} {name:<6} median {statistics.median(rates):6.0f} ticks/s   runs "
                  + " ".join(f"{r:.0f}" for r in rates))


if __name__ == "__main__":
    main()
