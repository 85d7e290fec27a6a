"""How straight a policy lifts off in its own training environment: the takeoff episodes of a
flight recipe flown by the policy's mean action, and how far each vehicle strays from the
line between where it stood and its goal. A drift seen here is learned, not a difference
between training and the autopilot (results/flight_task.md, "Moving goals"). `--legs` flies
mission legs instead (`leg_fraction`: the goal carried 1.5-4 m at the cruise speed), the
case of a mission's cruise.

    python tools/takeoff_drift.py [--vehicle tiltrotor] [--policy P] [--config flight_tiltrotor] [--noisy] [--standing] [--legs]

By default the conditions' noise, delay, disturbance and dynamics spread are off, and the goal
moves as the recipe says (`--standing`: it stands at its end, as before moving goals).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from autopilot.control.policy import NumpyActor, shipped_policy
from learn.envs import HoverBatch
from learn.ppo import load_config, training_task
from sitl.faults import FaultConfig, Randomisation
from vectorpilot.observation import heading_error_rad
from vectorpilot.vehicle import load_vehicle

QUIET = dict(delay_steps_max=0, position_noise_m=0.0, velocity_noise_mps=0.0, attitude_noise_rad=0.0, rate_noise_rads=0.0,
             tilt_noise_rad=0.0, disturbance_force_g=0.0, dynamics_spread=0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicle", default="tiltrotor", choices=["quadcopter", "tiltrotor"])
    parser.add_argument("--policy", help="policy .npz (default: the shipped one)")
    parser.add_argument("--config", help="flight recipe (default: flight_tiltrotor or flight)")
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--steps", type=int, help="control steps per episode (200 = 2 s; legs 500 = 5 s, the longest leg's time)")
    parser.add_argument("--noisy", action="store_true", help="keep the recipe's noise, delay and disturbance")
    parser.add_argument("--standing", action="store_true", help="goals stand at their end")
    parser.add_argument("--legs", action="store_true", help="mission legs instead of takeoffs")
    args = parser.parse_args()
    if args.legs and args.standing:
        parser.error("--standing stands the takeoff goals; a leg's goal always moves")
    args.steps = args.steps or (500 if args.legs else 200)
    cfg = load_config(args.config or ("flight_tiltrotor" if args.vehicle == "tiltrotor" else "flight"))
    actor = NumpyActor.load(args.policy or shipped_policy(args.vehicle))
    changes = dict(takeoff_fraction=0.0 if args.legs else 1.0, landing_fraction=0.0, leg_fraction=1.0 if args.legs else 0.0,
                   action_history=actor.layout.action_history, delay_input=actor.layout.delay_input,
                   **({} if args.noisy else QUIET))   # the policy's own layout
    if args.standing:
        changes["goal_speed_mps"] = 0.0
    conditions = dataclasses.replace(cfg.flight, **changes)
    batch = HoverBatch(load_vehicle(args.vehicle), training_task(cfg), args.episodes, FaultConfig(), Randomisation(), conditions)
    for i in range(args.episodes):
        batch.seed(i, 1 + i)
    obs = batch.reset_envs(range(args.episodes))
    start, end = batch.vehicles.position_m.copy(), batch.goal_end.copy()
    line = end - start
    drift, flying = np.zeros(args.episodes), np.ones(args.episodes, dtype=bool)
    for _ in range(args.steps):
        obs, _, terminated, _, _ = batch.step(np.stack([actor(o) for o in obs]))
        flying &= ~terminated                      # an episode that ended keeps its drift until then
        along = np.clip(((batch.vehicles.position_m - start) * line).sum(1) / (line * line).sum(1), 0.0, 1.0)
        off = np.linalg.norm(batch.vehicles.position_m - (start + along[:, None] * line), axis=1)
        drift = np.where(flying, np.maximum(drift, off), drift)
    final = np.linalg.norm(batch.vehicles.position_m - end, axis=1)[flying]
    heading = np.degrees(np.abs(heading_error_rad(batch.true_obs)))[flying]
    kind = "legs" if args.legs else "takeoffs"
    print(f"{args.vehicle} {args.policy or 'shipped'}: {args.episodes} {kind}, {args.steps} steps, "
          f"{'noisy' if args.noisy else 'quiet'}, goals {'standing' if args.standing else 'as the recipe moves them'}")
    print(f"  largest distance from the line: median {np.median(drift):.2f} m, p90 {np.percentile(drift, 90):.2f} m, "
          f"max {drift.max():.2f} m; {(~flying).sum()} ended early; "
          f"at the end: distance to the goal median {np.median(final):.2f} m, heading error p95 {np.percentile(heading, 95):.1f} deg")


if __name__ == "__main__":
    main()
