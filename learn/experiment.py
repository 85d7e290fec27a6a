"""The whole training pipeline over seeds, one job per seed and method on `vectorpilot.fanout`.

The paper's task, per seed: the quadcopter stage, then the tilt-rotor from it
(Developmental-NN); and, independently, the tilt-rotor from scratch for the same steps
(Conventional-NN). The flight task, per seed: the two pilots the autopilot ships, each from
scratch on its bundled recipe (`FLIGHT_RECIPES`), side by side.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from learn.export import export_trained_policy
from learn.ppo import PPOConfig, load_config, train
from learn.recipes import FLIGHT_RECIPES, run_name
from learn.transfer import developmental_agent
from vectorpilot.fanout import FanOut, run_jobs
from vectorpilot.vehicle import load_vehicle


def run_dirs(root: Path, seed: int) -> dict[str, Path]:
    return {"quadcopter": root / f"quadcopter-seed{seed}", "developmental": root / f"tiltrotor-dev-seed{seed}",
            "conventional": root / f"tiltrotor-conv-seed{seed}"}


def developmental_pipeline(cfg: PPOConfig, seed: int, root: Path, physics_threads: int | None = None) -> dict:
    """Quadcopter stage, then the tilt-rotor stage with A1, A2 transferred and frozen."""
    dirs = run_dirs(root, seed)
    start = time.perf_counter()
    quad = train(load_vehicle("quadcopter"), cfg, seed=seed, out_dir=dirs["quadcopter"], physics_threads=physics_threads)
    export_trained_policy(quad.agent.actor, dirs["quadcopter"] / "policy.npz", cfg.flight)
    quad_seconds = time.perf_counter() - start
    dev = train(load_vehicle("tiltrotor"), cfg, seed=seed, agent=developmental_agent(quad.agent, cfg, seed),
                out_dir=dirs["developmental"], physics_threads=physics_threads)
    export_trained_policy(dev.agent.actor, dirs["developmental"] / "policy.npz", cfg.flight)
    return {"seed": seed, "method": "developmental", "quad_seconds": quad_seconds,
            "tilt_seconds": time.perf_counter() - start - quad_seconds,
            "steps": quad.global_step + dev.global_step}


def conventional_run(cfg: PPOConfig, seed: int, root: Path, physics_threads: int | None = None) -> dict:
    """The same tilt-rotor actor trained from scratch for the same number of steps: `train`'s own
    fresh agent, drawn from the seed, so the seed gives the policy `vectorpilot train --vehicle
    tiltrotor --seed N` gives."""
    dirs = run_dirs(root, seed)
    start = time.perf_counter()
    conv = train(load_vehicle("tiltrotor"), cfg, seed=seed, out_dir=dirs["conventional"], physics_threads=physics_threads)
    export_trained_policy(conv.agent.actor, dirs["conventional"] / "policy.npz", cfg.flight)
    return {"seed": seed, "method": "conventional", "tilt_seconds": time.perf_counter() - start, "steps": conv.global_step}


def run_experiment(cfg: PPOConfig, seeds, root: Path, fanout: FanOut | None = None, conventional: bool = True,
                   physics_threads: int | None = None) -> list[dict]:
    """Every seed's developmental pipeline (and Conventional-NN), each a job; `root` must be
    a folder every worker writes to (on a cluster of several machines, a shared one)."""
    root = root.resolve()
    jobs = [(developmental_pipeline, cfg, s, root, physics_threads) for s in seeds]
    if conventional:
        jobs += [(conventional_run, cfg, s, root, physics_threads) for s in seeds]
    return run_jobs(run_stage, jobs, fanout, label="trainings")


def run_stage(stage, cfg: PPOConfig, seed: int, root: Path, physics_threads: int | None = None) -> dict:
    """One job of the experiment: a pipeline function for one seed."""
    return stage(cfg, seed, root, physics_threads)


def flight_run(vehicle: str, cfg: PPOConfig, seed: int, root: Path, physics_threads: int | None = None) -> dict:
    """One flight-task pilot from scratch: the policy `vectorpilot train --vehicle V --config
    FLIGHT_RECIPES[V] --seed N` trains, in the folder it names."""
    out = root / run_name(vehicle, FLIGHT_RECIPES[vehicle], seed)
    start = time.perf_counter()
    result = train(load_vehicle(vehicle), cfg, seed=seed, out_dir=out, physics_threads=physics_threads)
    export_trained_policy(result.agent.actor, out / "policy.npz", cfg.flight)
    return {"seed": seed, "vehicle": vehicle, "recipe": FLIGHT_RECIPES[vehicle], "seconds": time.perf_counter() - start,
            "steps": result.global_step}


def flight_recipes(steps: int | None = None) -> dict[str, PPOConfig]:
    """Each vehicle's bundled flight recipe, `steps` long if given."""
    recipes = {vehicle: load_config(recipe) for vehicle, recipe in FLIGHT_RECIPES.items()}
    return recipes if steps is None else {v: dataclasses.replace(cfg, total_steps=steps) for v, cfg in recipes.items()}


def run_flight_experiment(recipes: dict[str, PPOConfig], seeds, root: Path, fanout: FanOut | None = None,
                          physics_threads: int | None = None) -> list[dict]:
    """Both flight pilots of every seed on `recipes` (`flight_recipes`), each a job (the
    tilt-rotors first: they take longest)."""
    root = root.resolve()
    jobs = [(vehicle, recipes[vehicle], s, root, physics_threads) for vehicle in FLIGHT_RECIPES for s in seeds]
    return run_jobs(flight_run, jobs, fanout, label="trainings")
