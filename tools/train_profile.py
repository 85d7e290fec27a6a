"""Where a PPO update's time goes: the environment's steps, the rest of the rollout (the
policy's inference, the buffers) and the update's minibatches, per update of a recipe, in
this thread's CPU time; and the steps per second of wall time.

    python tools/train_profile.py [--vehicle tiltrotor] [--config flight_tiltrotor] [--updates 20] [--repeats 3]
    python tools/train_profile.py --compare-numpy-tanh     # the same, alternating with numpy's tanh as the activation

`--compare-numpy-tanh` runs the networks on numpy's tanh kernel (torch's own backward) in
place of `torch.tanh`. How much that saves depends on the CPU: torch 2.13's CPU tanh took
about 4 ns an element and numpy's 0.5 where it was first measured (2026-12-20: 15-18% of an update);
on an AVX2 AMD EPYC (stop 38) they take 3.5 and 2.9 ns, and the update barely changes.
The training stays on `torch.tanh`: numpy's values differ by an ulp, and a seed then trains
another policy than the one its results record (results/flight_task.md, *Training time*).

The first two updates of each run are left out (imports, first allocations); runs alternate
when comparing, and the figures are medians over the repeats, since the machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numpy as np
import torch

from learn import ppo
from learn.envs import HoverVecEnv
from vectorpilot.vehicle import load_vehicle

WARM_UPDATES = 2
torch_tanh = torch.tanh   # the training's activation, kept while --compare-numpy-tanh swaps torch.tanh


def _numpy_tanh_values(x: torch.Tensor) -> torch.Tensor:
    return torch.from_numpy(np.tanh(x.detach().numpy()))


class _NumpyTanh(torch.autograd.Function):
    """tanh with numpy's kernel forward and torch's own backward (`tanh_backward`)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        y = _numpy_tanh_values(x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)


def numpy_tanh(x: torch.Tensor) -> torch.Tensor:
    if torch.is_grad_enabled() and x.requires_grad:
        return _NumpyTanh.apply(x)
    return _numpy_tanh_values(x)


def check_numpy_tanh() -> None:
    """The variant computes what torch.tanh does, to an ulp, values and gradients."""
    x = torch.linspace(-12.0, 12.0, 4001, requires_grad=True)
    reference = x.detach().clone().requires_grad_(True)
    numpy_tanh(x).pow(2).sum().backward()
    torch_tanh(reference).pow(2).sum().backward()
    torch.testing.assert_close(numpy_tanh(x.detach()), torch_tanh(x.detach()), rtol=0, atol=2e-7)
    torch.testing.assert_close(x.grad, reference.grad, rtol=0, atol=1e-6)


def profile_run(vehicle: str, config: str, updates: int) -> dict:
    """One training run of `updates` updates: the CPU milliseconds per update in each part."""
    cfg = ppo.load_config(config)
    cfg = dataclasses.replace(cfg, total_steps=cfg.num_envs * cfg.num_steps * (updates + WARM_UPDATES),
                              checkpoint_every=10**9)
    clock = {"env": 0.0, "env_end": 0.0, "update": 0.0}
    marks = []
    step = HoverVecEnv.step

    def timed_step(self, action):
        begin = time.thread_time()
        result = step(self, action)
        clock["env_end"] = time.thread_time()
        clock["env"] += clock["env_end"] - begin
        return result

    def on_update(_row):
        now = time.thread_time()
        clock["update"] += now - clock["env_end"]
        marks.append((now, time.perf_counter(), clock["env"], clock["update"]))

    HoverVecEnv.step = timed_step
    try:
        ppo.train(load_vehicle(vehicle), cfg, seed=0, on_update=on_update)
    finally:
        HoverVecEnv.step = step
    (cpu0, wall0, env0, upd0), (cpu1, wall1, env1, upd1) = marks[WARM_UPDATES - 1], marks[-1]
    n = len(marks) - WARM_UPDATES
    env, update = (env1 - env0) / n, (upd1 - upd0) / n
    return {"total_ms": 1e3 * (cpu1 - cpu0) / n, "env_ms": 1e3 * env, "update_ms": 1e3 * update,
            "rollout_rest_ms": 1e3 * ((cpu1 - cpu0) / n - env - update),
            "steps_per_s": n * cfg.num_envs * cfg.num_steps / (wall1 - wall0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", default="tiltrotor", choices=("quadcopter", "tiltrotor"))
    parser.add_argument("--config", default="flight_tiltrotor")
    parser.add_argument("--updates", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--compare-numpy-tanh", action="store_true",
                        help="alternate with numpy's tanh kernel as the networks' activation")
    args = parser.parse_args()
    variants = {"torch.tanh": torch_tanh}
    if args.compare_numpy_tanh:
        check_numpy_tanh()
        variants["numpy tanh"] = numpy_tanh
    runs = {name: [] for name in variants}
    try:
        for _ in range(args.repeats):
            for name, activation in variants.items():
                torch.tanh = activation   # the networks call torch.tanh at each forward pass
                runs[name].append(profile_run(args.vehicle, args.config, args.updates))
    finally:
        torch.tanh = torch_tanh
    print(f"{args.vehicle} {args.config}, {args.updates} updates, medians of {args.repeats} (CPU ms per update):")
    for name, results in runs.items():
        med = {k: statistics.median(r[k] for r in results) for k in results[0]}
        print(f"  {name:10s}: {med['total_ms']:.0f} ms = env {med['env_ms']:.0f} + rollout rest "
              f"{med['rollout_rest_ms']:.0f} + update {med['update_ms']:.0f}; {med['steps_per_s']:,.0f} steps/s")


if __name__ == "__main__":
    main()
