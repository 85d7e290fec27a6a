"""`vectorpilot evaluate`: the paper's experiments from trained runs, into `results/`.

(a) reward curves of Developmental-NN and Conventional-NN over seeds (Fig. 3) and the
steps each needs to reach 90% of its final reward; (b) the fault ablation (Table 3) for
the two policies and the PID, and again under flight conditions (a late link and sensor
noise) with the shipped flight-task policy beside them; (c) ten thrown starts flown by the developmental policy
(Fig. 4, 5a-c); (d) waypoints flown by the policy and by the PID (Fig. 5d).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from vectorpilot import fanout

PAPER_ABLATION = {"Conventional-NN (paper)": {1: 80, 2: 66, 3: 31, 4: 19},
                  "Developmental-NN (paper)": {1: 92, 2: 82, 3: 49, 4: 24}}
FLIGHT_TASK = "flight-task policy (shipped)"
WAYPOINTS = [(0.0, 0.0, 3.0), (3.0, 0.0, 3.0), (3.0, 3.0, 4.0), (0.0, 3.0, 4.0), (0.0, 0.0, 3.0)]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="folder of `vectorpilot experiment` runs")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--policy-seed", default="best",
                        help="seed whose policies fly (b)-(d): a number, or best (default): the seed whose weaker "
                             "vehicle hovers best on the selection starts (the reported hover starts play no part)")
    parser.add_argument("--trials", type=int, default=100, help="trials per ablation column (default 100)")
    parser.add_argument("--flight-delay-ms", type=float, default=30.0, metavar="MS",
                        help="the second Table 3 flies through a sim link this late, on the sensor estimator's noise "
                             "(default 30)")
    fanout.add_arguments(parser)
    parser.add_argument("--out", type=Path, default=Path("results"))


def run(args: argparse.Namespace) -> int:
    with fanout.from_arguments(args) as jobs:
        return _evaluate(args, jobs)


def _evaluate(args: argparse.Namespace, jobs: fanout.FanOut) -> int:
    import functools

    import numpy as np

    from autopilot.control import make_controller
    from autopilot.control.pid import CascadedPID
    from autopilot.control.policy import PolicyController, load_actor
    from learn.evaluate import (best_seed, distance_text, fault_ablation, fly_waypoints, hover_scores, reward_curves,
                                steps_to_fraction, write_ablation, write_hover)
    from learn.experiment import run_dirs
    from learn.task import HoverTask
    from learn.trials import TrialConditions, run_trial
    from vectorpilot.config import ConfigError
    from vectorpilot.plotting import plot_flight
    from vectorpilot.simlink import periods_text
    from vectorpilot.vehicle import load_vehicle

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    tilt = load_vehicle("tiltrotor")
    summary: dict = {"command": " ".join(["vectorpilot", *sys.argv[1:]]), "commit": _commit()}
    experiment = args.runs / "experiment.json"
    if experiment.exists():
        recorded = json.loads(experiment.read_text())
        if recorded.get("task") == "flight":
            raise ConfigError(f"{args.runs}: a flight-task experiment; evaluate runs the paper's experiments on "
                              "`vectorpilot experiment` (--task paper) runs. Score a flight pilot with `vectorpilot hover "
                              "--vehicle V --controller policy --policy P` and `vectorpilot bench flights --policy P`")
        summary["training"] = {"config": recorded.get("config"), "settings": recorded.get("settings")}
    dirs = {s: run_dirs(args.runs, s) for s in args.seeds}
    curves = {"Developmental-NN": [dirs[s]["developmental"] for s in args.seeds if (dirs[s]["developmental"] / "metrics.csv").exists()],
              "Conventional-NN": [dirs[s]["conventional"] for s in args.seeds if (dirs[s]["conventional"] / "metrics.csv").exists()]}
    curves = {k: v for k, v in curves.items() if v}
    if curves:
        reward_curves(curves, out)
        speed = {}
        for method, paths in curves.items():
            steps = [steps_to_fraction(p / "metrics.csv") for p in paths]
            speed[method] = {"mean": statistics.mean(steps), "std": statistics.pstdev(steps), "seeds": len(steps)}
            print(f"(a) {method}: 90% of final reward after {speed[method]['mean']:,.0f} +- {speed[method]['std']:,.0f} steps "
                  f"({len(steps)} seeds)")
        summary["steps_to_90_percent"] = speed
    hover = hover_scores(dirs, fanout=jobs)
    if hover:
        write_hover(hover, out)
        summary["hover"] = hover
        for row in hover:
            print(f"    hover seed {row['seed']} {row['vehicle']:<10} selection {row['selection_reached']}/{row['selection_of']}  "
                  f"report {row['report_reached']}/{row['report_of']} (left the cube {row['report_left_cube']}, "
                  f"final {distance_text(row['report_median_final_m'])})")
    if args.policy_seed == "best":
        if not hover:
            raise ConfigError(f"--policy-seed best: no trained policies under {args.runs}")
        policy_seed = best_seed(hover)
    else:
        try:
            policy_seed = int(args.policy_seed)
        except ValueError:
            raise ConfigError(f"--policy-seed {args.policy_seed!r}: expected a number or best") from None
    summary["policy_seed"] = policy_seed
    print(f"    policies of seed {policy_seed} fly (b)-(d)")
    chosen = dirs[policy_seed] if policy_seed in dirs else run_dirs(args.runs, policy_seed)
    controllers = {"PID": functools.partial(CascadedPID, tilt)}
    for name, key in (("Developmental-NN", "developmental"), ("Conventional-NN", "conventional")):
        path = chosen[key] / "policy.npz"
        if path.exists():
            controllers[name] = functools.partial(PolicyController, tilt, load_actor(path))
    table = fault_ablation(tilt, controllers, trials=args.trials, fanout=jobs)
    write_ablation(table, args.trials, out, PAPER_ABLATION)
    summary["ablation"] = table
    _print_ablation(table, args.trials)
    # The same starts and faulty servos under flight conditions, with the flight-task policy beside them.
    flight = TrialConditions.flight(args.flight_delay_ms)
    through = f"through a {args.flight_delay_ms:g} ms link ({periods_text(flight.delay_steps, 'control period')} late) on sensor noise"
    flight_controllers = {**controllers, FLIGHT_TASK: functools.partial(make_controller, tilt, "policy")}
    flight_table = fault_ablation(tilt, flight_controllers, trials=args.trials, fanout=jobs, conditions=flight)
    write_ablation(flight_table, args.trials, out, name="ablation_flight", conditions=through)
    summary["ablation_flight"] = {"delay_ms": args.flight_delay_ms, "delay_steps": flight.delay_steps,
                                  "table": flight_table}
    _print_ablation(flight_table, args.trials, f"  ({args.flight_delay_ms:g} ms, sensor noise)")
    flyer = "Developmental-NN" if "Developmental-NN" in controllers else "PID"
    starts = []
    for seed in range(10):
        result = run_trial(tilt, HoverTask.ablation(max_steps=600), controllers[flyer](), 200 + seed, record=True)
        starts.append(result)
        tr = result.trajectory
        plot_flight(out / f"thrown_start_{seed}.png", tr["time_s"], tr["position_m"], tr["quaternion_wxyz"],
                    tr["tilt_rad"], np.array([0.0, 0.0, 3.0]), f"{flyer}, thrown start {seed}")
    summary["thrown_starts_reached"] = sum(r.reached for r in starts)
    print(f"(c) {flyer}: {summary['thrown_starts_reached']}/10 thrown starts reached the goal")
    flights = {name: fly_waypoints(tilt, controllers[name](), WAYPOINTS) for name in (flyer, "PID")}
    _plot_waypoints(flights, out / "waypoints.png")
    summary["waypoints"] = {name: {"reached": len(f["reached_steps"]), "of": len(WAYPOINTS),
                                   "seconds": float(f["reached_steps"][-1] * tilt.timestep_s) if len(f["reached_steps"]) else None}
                            for name, f in flights.items()}
    for name, f in summary["waypoints"].items():
        print(f"(d) {name}: {f['reached']}/{f['of']} waypoints" + (f" in {f['seconds']:.1f} s" if f["seconds"] else ""))
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    print(f"results in {out}/")
    return 0


def _print_ablation(table: dict, trials: int, where: str = "") -> None:
    for name, row in table.items():
        print(f"(b) {name:<17} " + "  ".join(f"{c} faulty: {n}/{trials}" for c, n in row.items()) + where)


def _plot_waypoints(flights: dict, path: Path) -> None:
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for k, (name, f) in enumerate(flights.items()):
        ax.plot(*f["position_m"].T, color=f"C{k}", label=name)
    ax.scatter(*np.asarray(WAYPOINTS).T, color="k", marker="x", s=60, label="waypoints")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
