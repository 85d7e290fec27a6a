"""What the Ray fan-out costs, measured: the same jobs through Ray (`vectorpilot.fanout`, start-up
and shut-down included) and through the local `multiprocessing` pool the project had before,
alternating, medians of several runs; and the throughput from one worker to two.

    python tools/fanout_bench.py overhead --repeats 3          # 200-start hover score, 5-seed experiment
    python tools/fanout_bench.py scaling --repeats 3           # evaluation trials on 1 and 2 workers
    python tools/fanout_bench.py tasks                         # Ray's start-up and cost per task

The baseline pool lives here only, as the yardstick: the project fans out through Ray alone.
Each job is the project's own job function with the project's own arguments, so both sides
do the same work; the wall time of each side includes starting and stopping its workers.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import multiprocessing
import statistics
import tempfile
import time
from pathlib import Path

from autopilot.control import make_controller
from learn.experiment import conventional_run, developmental_pipeline, run_stage
from learn.ppo import load_config
from learn.task import HoverTask
from learn.trials import run_trial_chunk
from vectorpilot.fanout import FanOut
from vectorpilot.vehicle import load_vehicle


def _starmap_pool(fn, jobs: list[tuple], workers: int) -> list:
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return pool.starmap(fn, jobs, chunksize=1)


def _ray(fn, jobs: list[tuple], workers: int) -> list:
    with FanOut(workers=workers) as fanout:
        return fanout.map(fn, jobs)


def hover_jobs(trials: int, workers: int) -> list[tuple]:
    """A 200-start hover score of the shipped quadcopter policy, chunked as `run_trials` chunks it."""
    params = load_vehicle("quadcopter")
    factory = functools.partial(make_controller, params, "policy", None)
    seeds = list(range(trials))
    size = max(1, len(seeds) // (4 * workers))
    return [(params, HoverTask(), factory, seeds[i:i + size], {}) for i in range(0, len(seeds), size)]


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
    cases = {"hover score, 200 starts": (run_trial_chunk, hover_jobs(args.trials, 2))}
    with tempfile.TemporaryDirectory() as folder:
        cases[f"experiment, 5 seeds x {args.steps:,} steps a stage"] = (run_stage, experiment_jobs(5, args.steps, Path(folder)))
        for name, (fn, jobs) in cases.items():
            pool, ray = [], []
            for _ in range(args.repeats):   # alternating, so drift on a shared machine hits both
                pool.append(_timed(lambda: _starmap_pool(fn, jobs, 2)))
                ray.append(_timed(lambda: _ray(fn, jobs, 2)))
            p, r = statistics.median(pool), statistics.median(ray)
            print(f"{name}: multiprocessing pool {p:.1f} s, Ray {r:.1f} s (median of {args.repeats}; runs "
                  f"{', '.join(f'{x:.1f}' for x in pool)} / {', '.join(f'{x:.1f}' for x in ray)}): "
                  f"Ray overhead {100 * (r - p) / p:+.1f}% of wall time", flush=True)


def scaling(args) -> None:
    times = {1: [], 2: []}
    for _ in range(args.repeats):
        for workers in (1, 2):
            times[workers].append(_timed(lambda: _ray(run_trial_chunk, hover_jobs(args.trials, workers), workers)))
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["overhead", "scaling", "tasks"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--trials", type=int, default=200, help="hover starts per score (default 200)")
    parser.add_argument("--steps", type=int, default=100_000, help="overhead: steps per training stage (default 100k)")
    args = parser.parse_args()
    {"overhead": overhead, "scaling": scaling, "tasks": tasks}[args.what](args)


if __name__ == "__main__":
    main()
