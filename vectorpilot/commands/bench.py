"""`vectorpilot bench env`: environment steps per second beside raw `mujoco.mj_step`;
`vectorpilot bench inference`: the actor's batch-1 latency in numpy beside eager torch.

Each repeat measures, back to back on the same compiled model (contacts and sensors
off, as the learning task has them): raw `mj_step` in a tight loop with random commands,
the single environment, and the vectorised environment, all with random actions
(episodes end and reset as they do early in training). Medians over repeats, since
this machine is shared and noisy; the ratio is taken per repeat, then its median.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from vectorpilot.vehicle import VEHICLES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("what", choices=["env", "inference"], help="what to measure")
    parser.add_argument("--repeats", type=int, default=5, help="measurements per figure; the median is printed")
    parser.add_argument("--seconds", type=float, default=1.0, help="length of each measurement")
    parser.add_argument("--num-envs", type=int, default=64, help="vehicles in the vectorised environment")
    parser.add_argument("--vehicle", choices=VEHICLES, action="append", help="measure only this vehicle (repeatable)")


def _rate(step, seconds: float, per_call: int) -> float:
    calls = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(50):
            step()
        calls += 50
        now = time.perf_counter()
        if now >= deadline:
            return calls * per_call / (now - start)


def measure_env(vehicle: str, num_envs: int, seconds: float) -> dict[str, float]:
    import mujoco

    from learn.envs import HoverEnv, HoverVecEnv

    vec = HoverVecEnv(num_envs, vehicle)
    vec.reset(seed=0)
    model = vec.vehicles.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    ctrl = rng.uniform(low, high, (1024, model.nu))
    counter = [0]

    def raw_step():
        k = counter[0] = (counter[0] + 1) & 1023
        data.ctrl[:] = ctrl[k]
        if k == 0:
            mujoco.mj_resetDataKeyframe(model, data, 0)
        mujoco.mj_step(model, data)

    single = HoverEnv(vehicle)
    single.reset(seed=0)
    single_actions = rng.uniform(-1, 1, (1024, vec.params.n_actuators))
    vec_actions = rng.uniform(-1, 1, (64, num_envs, vec.params.n_actuators))

    def single_step():
        k = counter[0] = (counter[0] + 1) & 1023
        single.step(single_actions[k])

    def vec_step():
        k = counter[0] = (counter[0] + 1) & 63
        vec.step(vec_actions[k])

    return {"raw": _rate(raw_step, seconds, 1), "single": _rate(single_step, seconds, 1),
            "vector": _rate(vec_step, seconds, num_envs)}


def measure_inference(vehicle: str, calls: int = 20000) -> dict[str, np.ndarray]:
    """Per-call latency (s) of the shipped actor at batch 1: numpy (the autopilot's) and eager torch."""
    import torch

    from autopilot.control.policy import NumpyActor, shipped_policy
    from learn.networks import make_actor

    runtime = NumpyActor.load(shipped_policy(vehicle))
    actor = make_actor(vehicle == "tiltrotor")
    with np.load(shipped_policy(vehicle)) as data:
        state = {k: torch.as_tensor(data[k], dtype=torch.float32) for k in actor.state_dict() if k in data.files}
    actor.load_state_dict(state, strict=False)
    torch.set_num_threads(1)
    obs = np.random.default_rng(0).normal(size=(calls, runtime.obs_dim))
    out = {}
    for name, fn in (("numpy", runtime), ("torch", lambda o: actor(torch.as_tensor(o, dtype=torch.float32)).numpy())):
        times = np.empty(calls)
        with torch.inference_mode():
            for i in range(calls):
                start = time.perf_counter()
                fn(obs[i])
                times[i] = time.perf_counter() - start
        out[name] = times[calls // 10:]
    return out


def run(args: argparse.Namespace) -> int:
    vehicles = args.vehicle or list(VEHICLES)
    if args.what == "inference":
        print("actor inference at batch 1 (shipped policies), microseconds")
        print(f"{'vehicle':<12} {'runtime':<8} {'p50':>7} {'p99':>7} {'max':>8}")
        for vehicle in vehicles:
            for name, times in measure_inference(vehicle).items():
                us = times * 1e6
                print(f"{vehicle:<12} {name:<8} {np.percentile(us, 50):>7.1f} {np.percentile(us, 99):>7.1f} {us.max():>8.1f}")
        return 0
    print(f"environment steps/s, median of {args.repeats} x {args.seconds:g} s, observation and reward included; "
          f"vectorised N = {args.num_envs}")
    print(f"{'vehicle':<12} {'raw mj_step':>12} {'single env':>12} {'vector env':>12} {'vector/raw':>11} {'single/raw':>11}")
    for vehicle in vehicles:
        runs = [measure_env(vehicle, args.num_envs, args.seconds) for _ in range(args.repeats)]
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        vec_ratio = statistics.median(r["vector"] / r["raw"] for r in runs)
        single_ratio = statistics.median(r["single"] / r["raw"] for r in runs)
        print(f"{vehicle:<12} {med['raw']:>12,.0f} {med['single']:>12,.0f} {med['vector']:>12,.0f} "
              f"{vec_ratio:>10.0%} {single_ratio:>11.0%}")
    return 0
