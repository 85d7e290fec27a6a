"""`vectorpilot hover`: one thrown start flown to the goal in-process, with a summary and a plot.

The PID (or a policy) brings the vehicle from a thrown-like state (the paper's ablation
start: within 1 m of (0, 0, 3), attitude within +-60 deg, tilts within +-60 deg) to the goal.
With `--trials N` it instead scores a controller on N seeded starts of the training
distribution (the hover target of the learning issue: within 0.2 m inside 1500 steps).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from vectorpilot import fanout
from vectorpilot.simlink import periods_text
from vectorpilot.vehicle import VEHICLES, load_vehicle


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", default="tiltrotor", help=f"{' or '.join(VEHICLES)}, or a vehicle YAML file")
    parser.add_argument("--seed", type=int, default=1, help="seed of the initial state (default 1)")
    parser.add_argument("--seconds", type=float, default=6.0, help="flight time in simulated seconds (default 6)")
    parser.add_argument("--faulty-servos", type=int, default=0, choices=range(5), help="tilt servos with the paper's fault")
    parser.add_argument("--controller", choices=["pid", "policy"], default="pid", help="who flies (default pid)")
    parser.add_argument("--policy", metavar="FILE", help="policy .npz or .onnx (default: the shipped one for the vehicle)")
    parser.add_argument("--plot", metavar="PNG", help="write the flight's figure here")
    parser.add_argument("--trials", type=int, metavar="N", help="score N seeded training starts (seeds 0..N-1) instead")
    parser.add_argument("--delay-ms", type=float, metavar="MS", help="with --trials: fly through a sim link delaying the "
                        "state by MS in real time, on the sensor estimator's noise (the flight conditions)")
    parser.add_argument("--lost", action="store_true", help="with --trials: list the starts not reached (where each "
                        "began, and whether the PID reaches it)")
    fanout.add_arguments(parser.add_argument_group("with --trials: where the trials run (vectorpilot.fanout)"))


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from autopilot.control import make_controller
    from autopilot.control.policy import PolicyError, shipped_policy
    from vectorpilot.config import ConfigError
    from learn.task import HoverTask
    from learn.trials import run_trial
    from vectorpilot.rotations import matrix_to_euler, quat_to_matrix

    params = load_vehicle(args.vehicle)
    if args.trials:
        return score(params, args)
    task = HoverTask.ablation()
    steps = max(1, int(round(args.seconds / (task.control_substeps * params.timestep_s))))
    task = dataclasses.replace(task, max_steps=steps)
    try:
        controller = make_controller(params, args.controller, args.policy)
    except PolicyError as exc:
        raise ConfigError(str(exc)) from None
    who = (f"policy {Path(args.policy).name if args.policy else shipped_policy(params.kind).name}"
           if args.controller == "policy" else "PID controller")
    result = run_trial(params, task, controller, args.seed, n_faulty_servos=args.faulty_servos, record=True)
    tr = result.trajectory
    goal = np.asarray(task.goal_m)
    start_euler = np.degrees(matrix_to_euler(quat_to_matrix(tr["quaternion_wxyz"][0])))
    final_euler = np.degrees(matrix_to_euler(quat_to_matrix(tr["quaternion_wxyz"][-1])))
    print(f"vehicle            {params.kind} ({who}, seed {args.seed})")
    print(f"start              {np.linalg.norm(tr['position_m'][0] - goal):.2f} m from the goal, "
          f"roll {start_euler[0]:+.0f} pitch {start_euler[1]:+.0f} yaw {start_euler[2]:+.0f} deg")
    if params.has_tilt:
        print(f"start tilts        {' '.join(f'{v:+.0f}' for v in np.degrees(tr['tilt_rad'][0]))} deg")
    if result.faulty_servos:
        print(f"faulty servos      {', '.join(result.faulty_servos)}")
    if result.reached:
        print(f"reached            within {task.success_radius_m} m after {result.steps_to_reach * params.timestep_s * task.control_substeps:.2f} s")
    else:
        print("reached            no" + (" (left the bound cube)" if result.left_bounds else ""))
    print(f"final              {result.final_distance_m * 100:.1f} cm from the goal after {args.seconds:g} s, "
          f"roll {final_euler[0]:+.1f} pitch {final_euler[1]:+.1f} deg")
    if params.has_tilt:
        print(f"final tilts        {' '.join(f'{v:+.1f}' for v in np.degrees(tr['tilt_rad'][-1]))} deg")
    if args.plot:
        from vectorpilot.plotting import plot_flight

        path = plot_flight(args.plot, tr["time_s"], tr["position_m"], tr["quaternion_wxyz"],
                           tr["tilt_rad"] if params.has_tilt else None, goal,
                           f"{params.kind}: {who} from a thrown start (seed {args.seed})")
        print(f"plot               {path}")
    return 0 if result.reached and result.final_distance_m <= task.success_radius_m else 1


def score(params, args: argparse.Namespace) -> int:
    """Reached / left the cube / final error over N training starts, fanned out on Ray."""
    import functools

    from autopilot.control import make_controller
    from learn.evaluate import hover_score
    from learn.task import HoverTask

    from learn.trials import TrialConditions

    conditions = TrialConditions() if args.delay_ms is None else TrialConditions.flight(args.delay_ms)
    factory = functools.partial(make_controller, params, args.controller, args.policy)
    with fanout.from_arguments(args) as jobs:
        result = hover_score(params, factory, range(args.trials), jobs, conditions)
    where = "" if args.delay_ms is None else (f" through a {args.delay_ms:g} ms link ({periods_text(conditions.delay_steps)}) "
                                              "on sensor noise")
    policy = f" {args.policy or '(shipped)'}" if args.controller == "policy" else ""
    print(f"{params.kind} {args.controller}{policy}{where}: reached {HoverTask().success_radius_m} m in "
          f"{result['reached']}/{result['of']} training starts; left the cube {result['left_cube']}; {_final_distance(result)}")
    if args.lost:
        for seed in result["lost"]:
            print(describe_lost_start(params, factory, seed, conditions))
    return 0


def _final_distance(result: dict) -> str:
    """The final distance of the starts that stayed in the cube (none may have)."""
    if result["left_cube"] == result["of"]:
        return "no final distance (every start left the cube)"
    from learn.evaluate import distance_text

    return f"final distance median {distance_text(result['median_final_m'])}, p95 {distance_text(result['p95_final_m'])}"


def describe_lost_start(params, make_controller, seed: int, conditions) -> str:
    """Where a start the controller lost began, how it ended, and whether the PID reaches it."""
    from autopilot.control import make_controller as controller_named
    from learn.task import HoverTask
    from learn.trials import run_trial
    from vectorpilot.rotations import tilt_cosine

    task = HoverTask()
    flown = run_trial(params, task, make_controller(), seed, record=True, conditions=conditions)
    pid = run_trial(params, task, controller_named(params, "pid"), seed, conditions=conditions, stop_when_reached=True)
    trajectory = flown.trajectory
    offset = trajectory["position_m"][0] - np.asarray(task.goal_m)
    from_level = np.degrees(np.arccos(np.clip(tilt_cosine(trajectory["quaternion_wxyz"][0]), -1.0, 1.0)))
    line = (f"  start {seed:4d}: {np.linalg.norm(offset):.2f} m from the goal (largest axis {np.abs(offset).max():.2f} m), "
            f"{from_level:.0f} deg from level")
    if params.has_tilt:
        line += f", servo tilts {' '.join(f'{v:+.0f}' for v in np.degrees(trajectory['tilt_rad'][0]))} deg"
    ended = (f"left the cube after {len(trajectory['time_s']) * params.timestep_s * task.control_substeps:.2f} s"
             if flown.left_bounds else f"ended {flown.final_distance_m:.2f} m away")
    return line + f"; {ended}; the PID " + ("reaches it" if pid.reached else "loses it too")
