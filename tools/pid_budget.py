"""The cascaded PID's CPU time per update, and a digest of every command it gave, over the
paper's thrown starts (the hover trials `tests/test_pid.py` and the ablation fly).

    python tools/pid_budget.py [--trials 4] [--repeats 3]
    PYTHONPATH=BEFORE python tools/pid_budget.py        # another checkout, to compare (same digest: same bits)

Per vehicle: microseconds of this thread's CPU per `CascadedPID.update` (median over the
repeats; each repeat flies the same trials), and the sha256 of the thrusts and tilt rates of
every update, so a faster PID can be shown to command the same bits.
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import time

import numpy as np

from autopilot.control.pid import CascadedPID
from learn.task import HoverTask
from learn.trials import run_trial
from vectorpilot.vehicle import load_vehicle


class _Timed(CascadedPID):
    """The PID, timing its updates and hashing what they command."""

    def __init__(self, params, digest):
        super().__init__(params)
        self.digest, self.cpu_s, self.calls = digest, 0.0, 0

    def update(self, state, setpoint, dt):
        start = time.thread_time()
        command = super().update(state, setpoint, dt)
        self.cpu_s += time.thread_time() - start
        self.calls += 1
        self.digest.update(np.asarray(command.thrust_n).tobytes() + np.asarray(command.tilt_rate_rads).tobytes())
        return command


def measure(vehicle: str, trials: int) -> tuple[float, str]:
    """Microseconds per update over `trials` thrown starts, and the digest of their commands."""
    params, digest = load_vehicle(vehicle), hashlib.sha256()
    cpu_s, calls = 0.0, 0
    for seed in range(trials):
        pid = _Timed(params, digest)
        run_trial(params, HoverTask.ablation(), pid, seed)
        cpu_s, calls = cpu_s + pid.cpu_s, calls + pid.calls
    return cpu_s / calls * 1e6, digest.hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"CascadedPID.update, thrown starts 0-{args.trials - 1}: us of CPU per update, median of {args.repeats}")
    for vehicle in ("tiltrotor", "quadcopter"):
        runs = [measure(vehicle, args.trials) for _ in range(args.repeats)]
        print(f"  {vehicle:<11} {statistics.median(us for us, _ in runs):6.0f} us   "
              f"(runs {', '.join(f'{us:.0f}' for us, _ in runs)})   commands sha256 {runs[0][1][:16]}")


if __name__ == "__main__":
    main()
