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
from learn.task import FlightConditions, HoverTask, distance_to_goal, out_of_bounds, sensed_state, sensing_bias
from sitl.faults import FaultConfig, Randomisation
from vectorpilot.fanout import FanOut, run_jobs
from vectorpilot.messages import ActuatorCommand, Setpoint, VehicleState
from vectorpilot.simlink import control_delay_periods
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


@dataclasses.dataclass(frozen=True)
class TrialConditions:
    """What a trial's controller flies through: its commands reach the rotors `delay_steps`
    control periods late, and it sees the state with the noise of `sensing` (a bias drawn
    from the trial's seed, white noise per step; `learn.task.sensed_state`)."""

    delay_steps: int = 0
    sensing: FlightConditions = FlightConditions()

    @classmethod
    def flight(cls, delay_ms: float = 30.0, period_s: float = 0.01) -> "TrialConditions":
        """The simulator's link delaying its frames by `delay_ms` in real time (`sitl --delay-ms`),
        on the flight recipe's sensor noise: the state arrives that late, and the simulator flies
        the answer from the step it arrives in (`control_delay_periods`: 30 ms is 3 periods)."""
        from learn.ppo import load_config

        sensing = load_config("flight").flight
        return cls(control_delay_periods(delay_ms * 1e-3, period_s),
                   FlightConditions(position_noise_m=sensing.position_noise_m, velocity_noise_mps=sensing.velocity_noise_mps,
                                    attitude_noise_rad=sensing.attitude_noise_rad, rate_noise_rads=sensing.rate_noise_rads,
                                    tilt_noise_rad=sensing.tilt_noise_rad))


def run_trial(params: VehicleParams, task: HoverTask, controller: Controller, seed: int, *,
              n_faulty_servos: int = 0, faults: FaultConfig | None = None, record: bool = False,
              stop_when_reached: bool = False, conditions: TrialConditions = TrialConditions()) -> TrialResult:
    """Fly one seeded hover trial for `task.max_steps` control steps (or until out of bounds)."""
    batch = HoverBatch(params, task, 1, faults or FaultConfig(), Randomisation())
    batch.seed(0, seed)
    broken = faulty_servos_for(seed, n_faulty_servos) if n_faulty_servos else ()
    if broken:
        batch.vehicles.set_faults(0, faulty_servos=broken)
    batch.episodes[0] = task.so3_episodes  # evaluation starts are the +-pi/3 attitudes, not SO(3)
    obs = batch.reset_envs([0])
    controller.reset()
    if hasattr(controller, "tell_delay"):   # a policy told the delay it flies through (the PID needs not be)
        controller.tell_delay(conditions.delay_steps)
    setpoint = Setpoint(position_m=np.asarray(task.goal_m, dtype=float))
    dt = task.control_substeps * params.timestep_s
    log = {k: [] for k in ("time_s", "position_m", "quaternion_wxyz", "tilt_rad", "thrust_n", "tilt_rate_rads")}
    reached_at, left = None, False
    noise_rng = np.random.default_rng([seed, 4243])
    bias = sensing_bias(conditions.sensing, noise_rng)
    sensing = conditions.sensing.enabled
    on_the_way: list[ActuatorCommand] = []
    for step in range(task.max_steps):
        state = batch.vehicles.state(0)
        command = controller.update(_sensed(conditions, state, bias, noise_rng) if sensing else state, setpoint, dt)
        if conditions.delay_steps:
            on_the_way.append(command)
            command = on_the_way.pop(0) if len(on_the_way) > conditions.delay_steps else _hover(params)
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


def _sensed(conditions: TrialConditions, state: VehicleState, bias: np.ndarray, rng: np.random.Generator) -> VehicleState:
    position, velocity, quat, rates, tilt = sensed_state(conditions.sensing, bias, rng.standard_normal(16), state.position_m,
                                                         state.velocity_mps, state.quaternion_wxyz,
                                                         state.angular_velocity_rads, state.tilt_rad)
    return dataclasses.replace(state, position_m=position, velocity_mps=velocity, quaternion_wxyz=quat,
                               angular_velocity_rads=rates, tilt_rad=tilt)


def _hover(params: VehicleParams) -> ActuatorCommand:
    """What the rotors hold before the first delayed command arrives."""
    return ActuatorCommand(thrust_n=np.full(4, params.hover_thrust_n), tilt_rate_rads=np.zeros(params.n_actuators - 4))


def run_trial_chunk(params: VehicleParams, task: HoverTask, make_controller, seeds: list[int], kwargs: dict) -> list[TrialResult]:
    """One job of `run_trials`: its trials one after another, each with a fresh controller."""
    return [run_trial(params, task, make_controller(), seed, **kwargs) for seed in seeds]


def run_trials(params: VehicleParams, task: HoverTask, make_controller, seeds, *, fanout: FanOut | None = None,
               **kwargs) -> list[TrialResult]:
    """Independent trials on `fanout` (in this process without one). Each trial is seeded, so
    the result does not depend on where it ran. About 16 jobs per worker: a Ray task costs
    about 1.5 ms, and small jobs leave little idle time at the end. `make_controller` must be
    picklable."""
    seeds = [int(seed) for seed in seeds]
    size = 1 if fanout is None else max(1, len(seeds) // (16 * fanout.capacity()))
    chunks = [seeds[i:i + size] for i in range(0, len(seeds), size)]
    results = run_jobs(run_trial_chunk, [(params, task, make_controller, chunk, kwargs) for chunk in chunks], fanout,
                       label="trials")
    return [result for chunk in results for result in chunk]
