"""Six deterministic lockstep flights of a checkout, for checking that a change leaves the
flights as they were: fly them with the old and the new checkout, then compare tick by tick.

    git worktree add /tmp/before <old commit>
    python tools/reference_flights.py /tmp/before out/ref-before
    python tools/reference_flights.py . out/ref-after
    for f in out/ref-before/*.mcap; do python tools/compare_ticks.py $f out/ref-after/$(basename $f); done

Each flight is a scripted hover (the autopilot arms at the first frame: no ground tool, so
nothing depends on the wall clock), with both processes from the checkout named.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from vectorpilot_cli.harness import end_simulator, free_port

# name: (vehicle, simulated seconds, sitl arguments, autopilot arguments)
FLIGHTS = {
    "tilt": ("tiltrotor", 10, [], []),
    "quad": ("quadcopter", 10, [], []),
    "tiltpid": ("tiltrotor", 6, [], ["--controller", "pid"]),
    "tiltsens": ("tiltrotor", 10, ["--sensor-noise", "typical", "--gust", "3,0.5,4,0,0"], ["--estimator", "sensors"]),
    "quadmotor": ("quadcopter", 10, ["--motor-scale", "1,1,0.3,1", "--faults-from", "4"], []),
    "tiltservo": ("tiltrotor", 8, ["--faulty-servo", "front"], []),
}


def fly(checkout: Path, out: Path, name: str) -> Path:
    vehicle, seconds, sitl_args, pilot_args = FLIGHTS[name]
    env, port, log = {**os.environ, "PYTHONPATH": str(checkout)}, free_port(), out / f"{name}.mcap"
    with tempfile.TemporaryDirectory() as state:
        sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicle", vehicle, "--port", str(port), "--duration",
                                 str(seconds), "--seed", "0", *sitl_args], cwd=checkout, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            pilot = subprocess.run([sys.executable, "-m", "autopilot", "--vehicle", vehicle, "--sim-port", str(port),
                                    "--hover", "1", "0.5", "2", "--timeout", "1", "--gcs-bind", "127.0.0.1:0", "--gcs-target",
                                    f"127.0.0.1:{free_port()}", "--state-dir", state, "--log", str(log), "--estimator",
                                    "truth", *pilot_args],
                                   cwd=checkout, env=env, capture_output=True, text=True, timeout=300)
        finally:
            end_simulator(sitl, 60.0)
    if pilot.returncode != 0:
        raise SystemExit(f"{name}: the autopilot failed:\n{pilot.stderr[-2000:]}")
    return log


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkout", type=Path)
    parser.add_argument("out", type=Path)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in FLIGHTS:
        print(fly(args.checkout.resolve(), args.out.resolve(), name))


if __name__ == "__main__":
    main()
