"""Where the vectorised environment's and the simulator's time goes, beside the floor of
`mj_step` on the same model: what the Python around the physics costs.

    python tools/env_profile.py env   [--vehicle tiltrotor] [--num-envs 64] [--flight] [--seconds 3] [--repeats 5]
    python tools/env_profile.py world [--vehicle tiltrotor] [--periods 3000] [--repeats 5]
    py-spy record -r 500 -f raw -o env.txt -- python tools/env_profile.py env --seconds 10 --repeats 1

env: vehicle-steps/s of `HoverVecEnv` with random actions (episodes end and reset as early in
training), beside a bare `mujoco.batch.Batch` of the same vehicles stepping (no Python around
it), and the microseconds per batch step outside the physics. `--flight` uses the flight
recipe's conditions (noise, delays, ground starts, randomised dynamics).
world: microseconds per control period of `SimWorld.step()` + `frame()` + `gps_fix()` with
typical sensor noise, beside bare `mj_step` x substeps + `mj_forward` on one MjData.
Times are this thread's CPU time, medians over repeats measured alternately, since the
machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import mujoco.batch
import numpy as np

from learn.envs import HoverVecEnv
from learn.ppo import load_config
from learn.task import FlightConditions
from sitl.model import build_model
from sitl.sensors import SensorNoise
from sitl.world import SimWorld
from vectorpilot.messages import ActuatorCommand
from vectorpilot.vehicle import load_vehicle


def _timed(run, calls: int) -> float:
    """CPU seconds per call of `run` (this thread's: less disturbed than wall time on a shared machine)."""
    start = time.thread_time()
    for _ in range(calls):
        run()
    return (time.thread_time() - start) / calls


def _calls_for(run, seconds: float) -> int:
    return max(10, int(seconds / max(_timed(run, 10), 1e-9)))


def profile_env(vehicle: str, num_envs: int, flight: bool, seconds: float, repeats: int) -> None:
    conditions = load_config("flight").flight if flight else FlightConditions()
    env = HoverVecEnv(num_envs, vehicle, conditions=conditions)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (64, num_envs, env.params.n_actuators))
    counter = [0]

    def env_step():
        counter[0] = (counter[0] + 1) & 63
        env.step(actions[counter[0]])

    model = build_model(env.params, contacts=conditions.ground, sensors=False)
    sims = mujoco.batch.Batch(model, num_envs, nthread=1)
    sims.reset(keyframe=model.key("hover").id)

    def bare_step():
        sims.step()

    env_calls, bare_calls = _calls_for(env_step, seconds), _calls_for(bare_step, seconds)
    env_s, bare_s = [], []
    for _ in range(repeats):
        env_s.append(_timed(env_step, env_calls))
        bare_s.append(_timed(bare_step, bare_calls))
    env_t, bare_t = statistics.median(env_s), statistics.median(bare_s)
    excess = statistics.median(e - b for e, b in zip(env_s, bare_s))
    print(f"{vehicle} N={num_envs}{' flight' if flight else ''}: env {num_envs / env_t:,.0f} vehicle-steps/s, "
          f"bare batch {num_envs / bare_t:,.0f}; outside the physics {excess * 1e6:.0f} us per batch step, "
          f"{excess / num_envs * 1e6:.2f} us per vehicle-step (medians of the paired differences)")


def profile_world(vehicle: str, periods: int, repeats: int) -> None:
    params = load_vehicle(vehicle)
    world = SimWorld(params, noise=SensorNoise.typical(), seed=0, start_position_m=(0.0, 0.0, 1.0))
    hover = ActuatorCommand(thrust_n=np.full(4, params.hover_thrust_n),
                            tilt_rate_rads=np.zeros(params.n_actuators - 4))
    world.apply(hover)

    def world_period():
        world.step()
        world.gps_fix(world.frame())

    model = build_model(params)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    substeps = max(1, int(round(world.period_usec * 1e-6 / params.timestep_s)))

    def bare_period():
        mujoco.mj_step(model, data, nstep=substeps)
        mujoco.mj_forward(model, data)

    world_s, bare_s = [], []
    for _ in range(repeats):
        world_s.append(_timed(world_period, periods))
        bare_s.append(_timed(bare_period, periods))
    world_t, bare_t = statistics.median(world_s) * 1e6, statistics.median(bare_s) * 1e6
    excess = statistics.median(w - b for w, b in zip(world_s, bare_s)) * 1e6
    print(f"{vehicle} SimWorld step + frame + gps_fix: {world_t:.1f} us per period, bare mj_step x {substeps} + "
          f"mj_forward {bare_t:.1f} us: {excess:.1f} us of Python around the physics, {excess / bare_t:.1f} x the physics "
          f"(median of the paired differences)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["env", "world"])
    parser.add_argument("--vehicle", choices=["tiltrotor", "quadcopter"], default="tiltrotor")
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--flight", action="store_true", help="env: the flight recipe's conditions")
    parser.add_argument("--seconds", type=float, default=3.0, help="env: length of each measurement")
    parser.add_argument("--periods", type=int, default=3000, help="world: control periods per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.what == "env":
        profile_env(args.vehicle, args.num_envs, args.flight, args.seconds, args.repeats)
    else:
        profile_world(args.vehicle, args.periods, args.repeats)


if __name__ == "__main__":
    main()
