"""The paper's experiments (Sec. 5): reward curves, the fault ablation, thrown starts and
waypoint navigation. Each returns its numbers and writes its CSV and PNG into a folder.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from autopilot.control.carrot import carrot
from learn.envs import HoverBatch
from learn.task import HoverTask
from learn.trials import TrialConditions, run_trials
from sitl.faults import FaultConfig, Randomisation
from vectorpilot.fanout import FanOut
from vectorpilot.messages import Setpoint
from vectorpilot.vehicle import VehicleParams

ABLATION_SEED0 = 100_000  # trial k of every column and every controller uses seed ABLATION_SEED0 + k


def fault_ablation(params: VehicleParams, controllers: dict, trials: int = 100, counts=(1, 2, 3, 4),
                   fanout: FanOut | None = None,
                   conditions: TrialConditions = TrialConditions()) -> dict[str, dict[int, int]]:
    """Successes out of `trials` per controller and number of faulty servos (Table 3), in the
    paper's ideal conditions or through `conditions` (a late link, sensor noise).

    Identical initial states, faulty servos and sensing noise for every controller: all depend
    on the trial's seed alone. Success: within 0.2 m of (0, 0, 3) inside 1500 steps."""
    task = HoverTask.ablation()
    seeds = range(ABLATION_SEED0, ABLATION_SEED0 + trials)
    table = {}
    for name, make in controllers.items():
        table[name] = {}
        for count in counts:
            results = run_trials(params, task, make, seeds, fanout=fanout, n_faulty_servos=count,
                                 stop_when_reached=True, conditions=conditions)
            table[name][count] = sum(r.reached for r in results)
    return table


def write_ablation(table: dict[str, dict[int, int]], trials: int, out: Path, paper: dict | None = None,
                   name: str = "ablation", conditions: str = "") -> Path:
    """`name`.csv and `name`.md; `conditions` says what the trials flew through, if not the paper's."""
    out.mkdir(parents=True, exist_ok=True)
    counts = sorted(next(iter(table.values())))
    with (out / f"{name}.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["controller", *[f"faulty_{c}" for c in counts], "trials"])
        for controller, row in table.items():
            writer.writerow([controller, *[row[c] for c in counts], trials])
    lines = [f"| controller | {' | '.join(f'{c} faulty' for c in counts)} |", f"|---|{'---|' * len(counts)}"]
    for controller, row in {**(paper or {}), **table}.items():
        lines.append(f"| {controller} | {' | '.join(str(row[c]) for c in counts)} |")
    path = out / f"{name}.md"
    where = f", {conditions}" if conditions else ""
    path.write_text(f"Successes out of {trials} trials (within 0.2 m of (0, 0, 3) inside 1500 steps{where}).\n\n"
                    + "\n".join(lines) + "\n")
    return path


def reward_curves(runs: dict[str, list[Path]], out: Path) -> Path:
    """Mean and spread of episode reward against steps, one line per method (Fig. 3)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    rows = []
    for k, (method, dirs) in enumerate(runs.items()):
        curves = [_metrics(d / "metrics.csv") for d in dirs]
        length = min(len(c[0]) for c in curves)
        steps = curves[0][0][:length]
        rewards = np.array([c[1][:length] for c in curves])
        mean, std = rewards.mean(axis=0), rewards.std(axis=0)
        ax.plot(steps, mean, label=f"{method} ({len(dirs)} seeds)", color=f"C{k}")
        ax.fill_between(steps, mean - std, mean + std, color=f"C{k}", alpha=0.25)
        rows += [(method, int(s), float(m), float(sd)) for s, m, sd in zip(steps, mean, std)]
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean episode reward")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "reward_curves.png", dpi=110)
    plt.close(fig)
    with (out / "reward_curves.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "global_step", "mean_episode_reward", "std_episode_reward"])
        writer.writerows(rows)
    return out / "reward_curves.png"


def _metrics(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with path.open() as f:
        rows = [r for r in csv.DictReader(f) if r["episode_reward"] not in ("", "nan")]
    return np.array([int(r["global_step"]) for r in rows]), np.array([float(r["episode_reward"]) for r in rows])


def steps_to_fraction(path: Path, fraction: float = 0.9) -> int:
    """Steps until the episode reward first reaches `fraction` of its final value."""
    steps, rewards = _metrics(path)
    final = rewards[-max(1, len(rewards) // 20):].mean()
    return int(steps[np.argmax(rewards >= fraction * final)])


def fly_waypoints(params: VehicleParams, controller, waypoints, *, seed: int = 0, radius_m: float = 0.2,
                  carrot_m: float = 1.0, max_steps: int = 6000) -> dict[str, np.ndarray]:
    """Fly `waypoints` in order through carrot setpoints; returns the path and when each was reached."""
    batch = HoverBatch(params, HoverTask.ablation(goal_m=tuple(waypoints[0])), 1, FaultConfig(), Randomisation())
    batch.seed(0, seed)
    batch.reset_envs([0])
    controller.reset()
    path, reached, index = [], [], 0
    for step in range(max_steps):
        state = batch.vehicles.state(0)
        path.append(state.position_m)
        target = np.asarray(waypoints[index], dtype=float)
        if np.linalg.norm(state.position_m - target) <= radius_m:
            reached.append(step)
            index += 1
            if index == len(waypoints):
                break
            target = np.asarray(waypoints[index], dtype=float)
        setpoint = Setpoint(position_m=carrot(state.position_m, target, carrot_m))
        command = controller.update(state, setpoint, params.timestep_s)
        batch.vehicles.step(command.thrust_n[None], command.tilt_rate_rads[None] if params.has_tilt else None)
    return {"position_m": np.array(path), "reached_steps": np.array(reached), "waypoints": np.asarray(waypoints)}


SELECTION_SEEDS = range(10_000, 10_200)   # choose the shipped seed on these starts...
REPORT_SEEDS = range(0, 200)              # ...and report on these, which played no part in choosing


def hover_score(params: VehicleParams, make_controller, seeds, fanout: FanOut | None = None,
                conditions: TrialConditions = TrialConditions(), task: HoverTask = HoverTask()) -> dict:
    """The hover target on `seeds` of `task`'s starts (by default the paper's training start
    distribution, goal (0, 0, 5)): starts reached within 0.2 m inside 1500 steps, starts that left
    the cube, and the median and 95th percentile final distance of the rest, and the seeds of the
    starts not reached (`lost`). `make_controller` must be picklable."""
    results = run_trials(params, task, make_controller, seeds, fanout=fanout, conditions=conditions)
    finals = [r.final_distance_m for r in results if not r.left_bounds]
    return {"reached": sum(r.reached for r in results), "of": len(results),
            "lost": [r.seed for r in results if not r.reached],
            "left_cube": sum(r.left_bounds for r in results),
            "median_final_m": float(np.median(finals)) if finals else float("nan"),
            "p95_final_m": float(np.percentile(finals, 95)) if finals else float("nan")}


def distance_text(metres: float) -> str:
    """A final distance for people: in millimetres, since a policy's median is a few hundredths
    of one (a PID's about 1 mm), which centimetres to one decimal print as 0.0."""
    millimetres = metres * 1000
    return f"{millimetres:.2f} mm" if millimetres < 10 else f"{millimetres:.0f} mm"


def hover_scores(runs: dict[int, dict[str, Path]], fanout: FanOut | None = None, selection=SELECTION_SEEDS,
                 report=REPORT_SEEDS) -> list[dict]:
    """`hover_score` for every seed's quadcopter and Developmental-NN, on a selection set and
    on a separate reporting set."""
    import functools

    from autopilot.control import make_controller
    from vectorpilot.vehicle import load_vehicle

    rows = []
    for seed, dirs in sorted(runs.items()):
        for vehicle, key in (("quadcopter", "quadcopter"), ("tiltrotor", "developmental")):
            path = dirs[key] / "policy.npz"
            if not path.exists():
                continue
            params = load_vehicle(vehicle)
            factory = functools.partial(make_controller, params, "policy", str(path))
            chosen_on = hover_score(params, factory, selection, fanout)
            reported = hover_score(params, factory, report, fanout)
            rows.append({"seed": seed, "vehicle": vehicle, "selection_reached": chosen_on["reached"],
                         "selection_of": chosen_on["of"], "report_reached": reported["reached"],
                         "report_of": reported["of"], "report_left_cube": reported["left_cube"],
                         "report_median_final_m": reported["median_final_m"], "report_p95_final_m": reported["p95_final_m"]})
    return rows


def write_hover(rows: list[dict], out: Path) -> Path:
    path = out / "hover.csv"
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def best_seed(rows: list[dict]) -> int:
    """The seed whose weaker vehicle reaches the most selection starts (ties: the lower seed)."""
    worst = {}
    for row in rows:
        worst[row["seed"]] = min(worst.get(row["seed"], row["selection_reached"]), row["selection_reached"])
    return min(worst, key=lambda s: (-worst[s], s))
