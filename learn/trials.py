"""Seeded hover trials of any controller on the hover task: the PID tests, the demo and
the paper's evaluations all run through `run_trial`.

A trial's initial state and its faulty servos depend only on its seed, so every
controller meets identical conditions (Sec. 5.2 of the paper).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from learn.envs import HoverBatch
from learn.task import HoverTask, distance_to_goal, out_of_bounds
from sitl.faults import FaultConfig, Randomisation
from vectorpilot.messages import ActuatorCommand, Setpoint, VehicleState
from vectorpilot.vehicle import ROTORS, VehicleParams


class Controller(Protocol):
    def reset(self) -> None: ...
    def update(self, state: VehicleState, setpoint: Setpoint, dt: float) -> ActuatorCommand: ...


@dataclasses.dataclass
class TrialResult:
    seed: int
    reached: bool                 # within the success radius at some step, before leaving the bounds
    steps_to_reach: int | None
    left_bounds: bool
    final_distance_m: float
    faulty_servos: tuple[str, ...]
    trajectory: dict[str, np.ndarray] | None = None


def faulty_servos_for(seed: int, count: int) -> tuple[str, ...]:
    """The `count` servos a trial disables, drawn from its seed alone."""
    rng = np.random.default_rng([seed, 7919])
    return tuple(ROTORS[i] for i in sorted(rng.choice(4, size=count, replace=False)))


def run_trial(params: VehicleParams, task: HoverTask, controller: Controller, seed: int, *,
              n_faulty_servos: int = 0, faults: FaultConfig | None = None, record: bool = False,
              stop_when_reached: bool = False) -> TrialResult:
    """Fly one seeded hover trial for `task.max_steps` control steps (or until out of bounds)."""
    batch = HoverBatch(params, task, 1, faults or FaultConfig(), Randomisation())
    batch.seed(0, seed)
    broken = faulty_servos_for(seed, n_faulty_servos) if n_faulty_servos else ()
    if broken:
        batch.vehicles.set_faults(0, faulty_servos=broken)
    batch.episodes[0] = task.so3_episodes  # evaluation starts are the +-pi/3 attitudes, not SO(3)
    obs = batch.reset_envs([0])
    controller.reset()
    setpoint = Setpoint(position_m=np.asarray(task.goal_m, dtype=float))
    dt = task.control_substeps * params.timestep_s
    log = {k: [] for k in ("time_s", "position_m", "quaternion_wxyz", "tilt_rad", "thrust_n", "tilt_rate_rads")}
    reached_at, left = None, False
    for step in range(task.max_steps):
        state = batch.vehicles.state(0)
        command = controller.update(state, setpoint, dt)
        if record:
            log["time_s"].append(state.time_s)
            log["position_m"].append(state.position_m)
            log["quaternion_wxyz"].append(state.quaternion_wxyz)
            log["tilt_rad"].append(state.tilt_rad)
            log["thrust_n"].append(command.thrust_n)
            log["tilt_rate_rads"].append(command.tilt_rate_rads)
        tilt_rate = command.tilt_rate_rads[None] if params.has_tilt else None
        batch.vehicles.step(command.thrust_n[None], tilt_rate, task.control_substeps)
        obs = batch.observe()
        if out_of_bounds(task, obs)[0]:
            left = True
            break
        if reached_at is None and distance_to_goal(obs)[0] <= task.success_radius_m:
            reached_at = step + 1
            if stop_when_reached:
                break
    trajectory = {k: np.array(v) for k, v in log.items()} if record else None
    return TrialResult(seed=seed, reached=reached_at is not None,
                       steps_to_reach=reached_at, left_bounds=left,
                       final_distance_m=float(distance_to_goal(obs)[0]), faulty_servos=broken, trajectory=trajectory)


def _run_one(job) -> TrialResult:
    params, task, make_controller, seed, kwargs = job
    return run_trial(params, task, make_controller(), seed, **kwargs)


def run_trials(params: VehicleParams, task: HoverTask, make_controller, seeds, *, processes: int = 1,
               **kwargs) -> list[TrialResult]:
    """Independent trials, fanned out over local processes (each trial is seeded, so the
    result does not depend on how many). `make_controller` must be picklable."""
    jobs = [(params, task, make_controller, int(seed), kwargs) for seed in seeds]
    if processes <= 1:
        return [_run_one(job) for job in jobs]
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(processes) as pool:
        return pool.map(_run_one, jobs, chunksize=max(1, len(jobs) // (4 * processes)))
