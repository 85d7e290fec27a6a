"""What the Ray fan-out costs, measured: the same jobs through Ray (`vectorpilot.fanout`, start-up
and shut-down included) and through the local `multiprocessing` pool the project had before,
alternating, medians of several runs; and the throughput from one worker to two.

    python tools/fanout_bench.py overhead --repeats 3          # 200-start hover score, 5-seed experiment
                                                               # (pool / embedded Ray / a Ray started once)
    python tools/fanout_bench.py scaling --repeats 3           # evaluation trials on 1 and 2 workers
    python tools/fanout_bench.py tasks                         # Ray's start-up and cost per task
    python tools/fanout_bench.py timeline --repeats 2          # where a hover score's extra time goes

The baseline pool lives here only, as the yardstick: the project fans out through Ray alone.
Each job is the project's own job function with the project's own arguments, so both sides
do the same work; the wall time of each side includes starting and stopping its workers.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import multiprocessing
import os
import secrets
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Every Ray of this benchmark is loopback only, the driver's end too, with token authentication
# as a cluster has it (Ray reads these at import).
os.environ.update(RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(16))

from autopilot.control import make_controller  # noqa: E402
from learn.experiment import conventional_run, developmental_pipeline, run_stage  # noqa: E402
from learn.ppo import load_config  # noqa: E402
from learn.task import HoverTask  # noqa: E402
from learn.trials import run_trial_chunk  # noqa: E402
from vectorpilot.fanout import FanOut  # noqa: E402
from vectorpilot.vehicle import load_vehicle  # noqa: E402
from vectorpilot_cli.harness import free_port  # noqa: E402


def _starmap_pool(fn, jobs: list[tuple], workers: int, chunksize: int = 1) -> list:
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return pool.starmap(fn, jobs, chunksize=chunksize)


def _ray(fn, jobs: list[tuple], workers: int, address: str | None = None) -> list:
    with FanOut(address=address, workers=workers) as fanout:
        return fanout.map(fn, jobs)


def hover_jobs(trials: int, size: int) -> list[tuple]:
    """A hover score of the shipped quadcopter policy on `trials` starts, `size` trials a job."""
    params = load_vehicle("quadcopter")
    factory = functools.partial(make_controller, params, "policy", None)
    seeds = list(range(trials))
    return [(params, HoverTask(), factory, seeds[i:i + size], {}) for i in range(0, len(seeds), size)]


def ray_chunk(trials: int, workers: int) -> int:
    """Trials per job as `learn.trials.run_trials` chunks them on Ray."""
    return max(1, trials // (16 * workers))


def experiment_jobs(seeds: int, steps: int, root: Path) -> list[tuple]:
    """The experiment's jobs: per seed the developmental pipeline and Conventional-NN."""
    cfg = dataclasses.replace(load_config("fast"), total_steps=steps)
    return ([(developmental_pipeline, cfg, s, root) for s in range(seeds)]
            + [(conventional_run, cfg, s, root) for s in range(seeds)])


def _timed(run) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


def overhead(args) -> None:
    """Three sides, alternating: the old pool, the embedded Ray each command starts and stops,
    and a Ray started once on this machine (`ray start`, loopback only) that commands reach
    with --address: its workers stay warm between commands."""
    # The pool as the project ran it: one trial a job, handed out `len // (4 * processes)` at a time.
    pool_hover = (run_trial_chunk, hover_jobs(args.trials, 1), max(1, args.trials // 8))
    cases = {f"hover score, {args.trials} starts": (pool_hover, (run_trial_chunk, hover_jobs(args.trials, ray_chunk(args.trials, 2))))}
    with tempfile.TemporaryDirectory() as folder, running_ray(2, Path(folder)) as address:
        if not args.hover_only:
            jobs = experiment_jobs(5, args.steps, Path(folder))
            cases[f"experiment, 5 seeds x {args.steps:,} steps a stage"] = ((run_stage, jobs, 1), (run_stage, jobs))
        for name, (baseline, ours) in cases.items():
            times = {"pool": [], "embedded": [], "running": []}
            for _ in range(args.repeats):   # alternating, so drift on a shared machine hits every side
                times["pool"].append(_timed(lambda: _starmap_pool(baseline[0], baseline[1], 2, baseline[2])))
                times["embedded"].append(_timed(lambda: _ray(*ours, 2)))
                times["running"].append(_timed(lambda: _ray(*ours, 2, address)))
            median = {side: statistics.median(t) for side, t in times.items()}
            runs = " / ".join(", ".join(f"{x:.1f}" for x in t) for t in times.values())
            print(f"{name} (median of {args.repeats}; runs {runs}): multiprocessing pool {median['pool']:.1f} s; "
                  f"embedded Ray {median['embedded']:.1f} s ({_percent(median['embedded'], median['pool'])}); "
                  f"running Ray {median['running']:.1f} s ({_percent(median['running'], median['pool'])})", flush=True)


def _percent(value: float, baseline: float) -> str:
    return f"{100 * (value - baseline) / baseline:+.1f}% of the pool's wall time"


RAY_WORKER_PORTS = range(10002, 20000)   # `ray start`'s default --min-worker-port .. --max-worker-port
RAY_FIXED_PORTS = (6379, 8265, 52365)     # its default GCS, dashboard and dashboard agent ports


def _head_port() -> int:
    """A free port for the head's GCS that none of Ray's own defaults claims: `ray start` refuses
    a --port inside its worker ports (this bench once drew 14386)."""
    while (port := free_port()) in RAY_WORKER_PORTS or port in RAY_FIXED_PORTS:
        pass
    return port


@contextlib.contextmanager
def running_ray(cpus: int, temp_dir: Path):
    """`ray start --head --block` on this machine, loopback only (node address 127.0.0.1), in a
    session of its own, so that stopping it ends its processes and no other Ray on the machine
    (a plain `ray stop` would stop them all); yields its address."""
    port = _head_port()
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    ray = str(Path(sys.executable).with_name("ray"))
    output = temp_dir / "ray-start.log"
    with output.open("w") as log:
        head = subprocess.Popen([ray, "start", "--head", "--block", "--port", str(port), "--node-ip-address", "127.0.0.1",
                                 "--num-cpus", str(cpus), "--include-dashboard", "false", "--temp-dir", str(temp_dir / "ray")],
                                env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1):
                    break
            except OSError:
                if head.poll() is not None or time.monotonic() > deadline:
                    said = output.read_text().strip().splitlines()[-5:]
                    raise RuntimeError(f"ray start --head on port {port} did not come up (exit code {head.poll()}): "
                                       + " | ".join(said)) from None
                time.sleep(0.2)
        yield f"127.0.0.1:{port}"
    finally:
        with contextlib.suppress(ProcessLookupError):   # a head that failed has ended its session already
            os.killpg(head.pid, signal.SIGKILL)
        head.wait()



def scaling(args) -> None:
    times = {1: [], 2: []}
    for _ in range(args.repeats):
        for workers in (1, 2):
            jobs = hover_jobs(args.trials, ray_chunk(args.trials, workers))
            times[workers].append(_timed(lambda: _ray(run_trial_chunk, jobs, workers)))
    one, two = statistics.median(times[1]), statistics.median(times[2])
    print(f"evaluation trials ({args.trials} hover starts) on Ray: 1 worker {one:.1f} s, 2 workers {two:.1f} s "
          f"(median of {args.repeats}): {one / two:.2f}x throughput", flush=True)


def tasks(args) -> None:
    """Ray's fixed and per-task costs: start-up, then trivial tasks after the workers are warm."""
    count = 2000
    for _ in range(args.repeats):
        start = time.perf_counter()
        with FanOut(workers=2) as fanout:
            fanout.map(pow, [(2, 2)] * 4)
            warm = time.perf_counter()
            fanout.map(pow, [(i, 2) for i in range(count)])
            done = time.perf_counter()
        stopped = time.perf_counter()
        print(f"Ray start-up and first tasks {warm - start:.2f} s, {1e3 * (done - warm) / count:.2f} ms per task "
              f"({count} trivial tasks on 2 workers), shut-down {stopped - done:.2f} s", flush=True)


def timed_trial_chunk(*args) -> tuple[int, float, float, float]:
    """`run_trial_chunk`, reporting where and when it ran: (pid, start, end, CPU seconds)."""
    start, cpu = time.time(), time.process_time()
    run_trial_chunk(*args)
    return os.getpid(), start, time.time(), time.process_time() - cpu


def timeline(args) -> None:
    """The same hover score on the pool and on the embedded Ray, alternating: when the first job
    started (the workers' start and imports), when each worker finished, and each worker's CPU
    time (what Ray's threads in a worker add)."""
    sides = {"pool": lambda: _starmap_pool(timed_trial_chunk, hover_jobs(args.trials, 1), 2, max(1, args.trials // 8)),
             "embedded Ray": lambda: _ray(timed_trial_chunk, hover_jobs(args.trials, ray_chunk(args.trials, 2)), 2)}
    for _ in range(args.repeats):
        for name, run in sides.items():
            start = time.time()
            jobs = run()
            total = time.time() - start
            workers: dict[int, list] = {}
            for pid, began, ended, cpu in jobs:
                workers.setdefault(pid, []).append((began, ended, cpu))
            first = min(began for _, began, _, _ in jobs) - start
            ends = sorted(max(e for _, e, _ in runs) - start for runs in workers.values())
            cpus = [sum(c for _, _, c in runs) for runs in workers.values()]
            print(f"{name}: {total:.1f} s; first job started at {first:.1f} s; workers done at "
                  f"{', '.join(f'{e:.1f}' for e in ends)} s; CPU per worker {', '.join(f'{c:.1f}' for c in cpus)} s",
                  flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["overhead", "scaling", "tasks", "timeline"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--trials", type=int, default=200, help="hover starts per score (default 200)")
    parser.add_argument("--steps", type=int, default=100_000, help="overhead: steps per training stage (default 100k)")
    parser.add_argument("--hover-only", action="store_true", help="overhead: the hover score alone")
    args = parser.parse_args()
    {"overhead": overhead, "scaling": scaling, "tasks": tasks, "timeline": timeline}[args.what](args)


if __name__ == "__main__":
    main()
