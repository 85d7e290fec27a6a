"""Sweeps of a training recipe on Ray Tune: settings x seeds, each trial a PPO run that
checkpoints its whole training state and is scored on the hover selection starts.

A spec (YAML) names the base recipe, the vehicle and the search:

    base: paper                 # fast | paper | flight | a PPO YAML (relative to the spec's folder)
    vehicle: quadcopter         # or tiltrotor
    search: grid                # grid: every combination of the lists; random: `samples` draws
    space:                      # PPOConfig field -> values
      control_substeps: [1, 5]
      sigma: [constant, learned]
    seeds: [0, 1, 2]
    steps: 2000000              # total_steps of every trial (default: the base recipe's)
    selection_trials: 200       # hover-score starts (the first of learn.evaluate.SELECTION_SEEDS)

With `search: random` a value is `{uniform: [lo, hi]}`, `{loguniform: [lo, hi]}` or
`{choice: [...]}` (a list is a choice too), and `samples: N` settings are drawn with
`sample_seed` (default 0), so a spec always means the same trials. Optional:
`checkpoint_every` (updates between a trial's checkpoints, default 10) and `max_failures`
(restarts of a trial whose worker died, default 3).

Trials run as Ray Tune trials on the fan-out's Ray (`vectorpilot.fanout.FanOut`: an embedded
loopback-only Ray, or a cluster by address), one CPU each. A trial reports its training state
every `checkpoint_every` updates; one whose worker process dies is restarted from its last
checkpoint and, training resuming exactly (`learn.ppo.train`), ends with the result it would
have had. Tune's storage is `OUT/tune`: on a cluster of several machines it must be a folder
every node sees (a shared file system); Tune's RunConfig(storage_path=...) also takes s3://.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import itertools
import math
import os
import shutil
import statistics
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from learn.ppo import PPOConfig, load_checkpoint, load_config, save_checkpoint, train, training_task
from learn.recipes import bundled_recipes, find_recipe
from vectorpilot.config import ConfigError, from_mapping, read_yaml
from vectorpilot.vehicle import VEHICLES

SWEEP_DIR = Path(__file__).parent / "sweeps"
SPEC_KEYS = ("base", "vehicle", "search", "samples", "sample_seed", "space", "seeds", "steps", "selection_trials",
             "checkpoint_every", "max_failures")
DISTRIBUTIONS = ("uniform", "loguniform", "choice")
FIGURES = ("reached", "of", "left_cube", "median_final_m", "p95_final_m", "episode_reward", "episode_s", "steps",
           "seconds", "resumed_from_step")


class SweepError(ConfigError):
    """A sweep spec that cannot be run; the message names the file and the key."""


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    path: Path
    base_name: str
    base: PPOConfig                 # the base recipe, its total_steps the sweep's
    vehicle: str
    search: str
    space: dict                     # as written
    settings: tuple[dict, ...]      # PPOConfig field -> value, one mapping per setting
    seeds: tuple[int, ...]
    selection_trials: int
    checkpoint_every: int
    max_failures: int

    @property
    def name(self) -> str:
        return self.path.stem

    @property
    def keys(self) -> list[str]:
        return list(self.space)

    def config(self, setting: dict) -> PPOConfig:
        return setting_config(self.base, setting)

    def trials(self) -> list[dict]:
        """Every setting x seed, numbered in the order they start: every setting's first seed,
        then every setting's second, so that the first trials to finish cover the settings."""
        pairs = [(i, setting, seed) for seed in self.seeds for i, setting in enumerate(self.settings)]
        return [{"index": k, "setting": i, "seed": seed, "values": setting} for k, (i, setting, seed) in enumerate(pairs)]


def setting_config(base: PPOConfig, setting: dict, where: str = "setting") -> PPOConfig:
    """`base` with a setting's values, validated as a PPO YAML's fields are."""
    return from_mapping(PPOConfig, {**dataclasses.asdict(base), **setting}, where)


def find_spec(name_or_path: str | Path) -> Path:
    """A bundled spec by name (`paper_table2`), or a spec file by path."""
    name = str(name_or_path).removesuffix(".yaml")
    path = Path(name_or_path)
    if (SWEEP_DIR / f"{name}.yaml").exists() and not path.is_file():
        return SWEEP_DIR / f"{name}.yaml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SWEEP_DIR.glob("*.yaml")))
        raise SweepError(f"{path}: no such sweep spec (bundled: {known})")
    return path


def load_spec(name_or_path: str | Path, steps: int | None = None) -> SweepSpec:
    """Read and validate a spec; `steps` overrides its `steps`. Every failure is one line naming the key."""
    path = find_spec(name_or_path)
    raw = read_yaml(path, SweepError)
    if not isinstance(raw, dict):
        raise SweepError(f"{path}: expected a mapping of keys ({', '.join(SPEC_KEYS)})")
    unknown = [k for k in raw if k not in SPEC_KEYS]
    if unknown:
        raise SweepError(f"{path}: unknown key {unknown[0]!r} (known: {', '.join(SPEC_KEYS)})")
    where = str(path)
    base_name = _string(raw.get("base", "fast"), f"{where}: base")
    base = _base_recipe(base_name, path)
    vehicle = _string(raw.get("vehicle", "quadcopter"), f"{where}: vehicle")
    if vehicle not in VEHICLES:
        raise SweepError(f"{where}: vehicle: {vehicle!r} is not one of {', '.join(VEHICLES)}")
    search = _string(raw.get("search", "grid"), f"{where}: search")
    if search not in ("grid", "random"):
        raise SweepError(f"{where}: search: {search!r} is not one of grid, random")
    total = steps if steps is not None else raw.get("steps", base.total_steps)
    base = from_mapping(PPOConfig, {**dataclasses.asdict(base), "total_steps": total}, f"{where}: steps")
    space = raw.get("space") or {}
    if not isinstance(space, dict):
        raise SweepError(f"{where}: space: expected a mapping of PPOConfig fields to values")
    fields = [f.name for f in dataclasses.fields(PPOConfig)]
    for key in space:
        if key not in fields:
            raise SweepError(f"{where}: space: {key!r} is not a PPOConfig field (known: {', '.join(fields)})")
    if search == "grid":
        if "samples" in raw or "sample_seed" in raw:
            raise SweepError(f"{where}: samples and sample_seed are for search: random")
        settings = _grid(space, where)
    else:
        if "samples" not in raw:
            raise SweepError(f"{where}: samples: search: random needs the number of settings to draw")
        samples = _integer(raw["samples"], f"{where}: samples", 1, 10_000)
        settings = _draws(space, samples, _integer(raw.get("sample_seed", 0), f"{where}: sample_seed", 0, 2**32 - 1),
                          base, where)
    for setting in settings:
        cfg = setting_config(base, setting, f"{where}: space")
        try:
            training_task(cfg)
        except ConfigError as exc:
            raise SweepError(f"{where}: space: {describe(setting)}: {exc}") from None
    seeds = raw.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds:
        raise SweepError(f"{where}: seeds: expected a list of integers, got {seeds!r}")
    seeds = tuple(_integer(s, f"{where}: seeds[{i}]", 0, 2**31 - 1) for i, s in enumerate(seeds))
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"{where}: seeds: {list(seeds)} repeats a seed")
    from learn.evaluate import SELECTION_SEEDS

    return SweepSpec(path=path, base_name=base_name, base=base, vehicle=vehicle, search=search, space=space,
                     settings=tuple(settings), seeds=seeds,
                     selection_trials=_integer(raw.get("selection_trials", 200), f"{where}: selection_trials", 1,
                                               len(SELECTION_SEEDS)),
                     checkpoint_every=_integer(raw.get("checkpoint_every", 10), f"{where}: checkpoint_every", 1, 10**6),
                     max_failures=_integer(raw.get("max_failures", 3), f"{where}: max_failures", 0, 100))


def _base_recipe(name: str, spec_path: Path) -> PPOConfig:
    path = find_recipe(name, spec_path.parent)
    if path is not None:
        return load_config(str(path))
    raise SweepError(f"{spec_path}: base: no recipe {name!r} (bundled: {bundled_recipes()}; or a PPO YAML file)")


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise SweepError(f"{where}: expected a name, got {value!r}")
    return value


def _integer(value: Any, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SweepError(f"{where}: expected an integer, got {value!r}")
    if not lo <= value <= hi:
        raise SweepError(f"{where}: {value} is outside {lo}..{hi}")
    return value


def _grid(space: dict, where: str) -> list[dict]:
    for key, values in space.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"{where}: space.{key}: a grid takes a list of values, got {values!r}")
    keys = list(space)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(space[k] for k in keys))]


def _draws(space: dict, samples: int, seed: int, base: PPOConfig, where: str) -> list[dict]:
    """`samples` settings drawn from the space's distributions by one seeded generator."""
    kinds = {}
    for key, value in space.items():
        if isinstance(value, list):
            value = {"choice": value}
        if not isinstance(value, dict) or len(value) != 1 or next(iter(value)) not in DISTRIBUTIONS:
            raise SweepError(f"{where}: space.{key}: expected one of {{uniform: [lo, hi]}}, {{loguniform: [lo, hi]}}, "
                             f"{{choice: [...]}}, got {value!r}")
        (kind, args), = value.items()
        if not isinstance(args, list) or not args:
            raise SweepError(f"{where}: space.{key}.{kind}: expected a list, got {args!r}")
        if kind != "choice":
            if len(args) != 2 or any(isinstance(a, bool) or not isinstance(a, (int, float)) for a in args) or args[0] >= args[1]:
                raise SweepError(f"{where}: space.{key}.{kind}: expected [lo, hi] with lo < hi, got {args!r}")
            if kind == "loguniform" and args[0] <= 0:
                raise SweepError(f"{where}: space.{key}.loguniform: lo must be above 0, got {args[0]!r}")
            for end in args:
                setting_config(base, {key: _as_field(key, end, base)}, f"{where}: space")
        kinds[key] = (kind, args)
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(samples):
        setting = {}
        for key, (kind, args) in kinds.items():
            if kind == "choice":
                setting[key] = args[int(rng.integers(len(args)))]
            elif kind == "uniform":
                setting[key] = _as_field(key, float(f"{rng.uniform(*args):.6g}"), base)
            else:
                setting[key] = _as_field(key, float(f"{math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))):.6g}"), base)
        draws.append(setting)
    return draws


def _as_field(key: str, value: float, base: PPOConfig):
    """A drawn number as the field takes it (integer fields: rounded)."""
    return int(round(value)) if isinstance(getattr(base, key), int) and not isinstance(getattr(base, key), bool) else value


def describe(setting: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in setting.items()) or "the base recipe"


# -- one trial (runs on a Ray worker) -------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class TrialJob:
    """What every trial of a sweep shares."""

    base: PPOConfig
    vehicle: str
    selection_trials: int
    checkpoint_every: int
    physics_threads: int | None = None   # each trial's physics threads (`learn.ppo.train`; None: its default)


def trial_figures(job: TrialJob, values: dict, seed: int, resume: dict | None,
                  on_checkpoint: Callable[[dict], None] | None, policy_path: Path) -> tuple[dict, dict]:
    """Train one trial (from `resume` if given), write its policy, score it on the selection
    starts; returns its figures and its final training state."""
    from autopilot.control import make_controller
    from learn.evaluate import SELECTION_SEEDS, hover_score
    from learn.export import export_trained_policy
    from vectorpilot.vehicle import load_vehicle

    cfg = dataclasses.replace(setting_config(job.base, values), checkpoint_every=job.checkpoint_every)
    params = load_vehicle(job.vehicle)
    result = train(params, cfg, seed=seed, resume=resume, on_checkpoint=on_checkpoint, physics_threads=job.physics_threads)
    policy = export_trained_policy(result.agent.actor, policy_path, cfg.flight)
    factory = functools.partial(make_controller, params, "policy", str(policy))
    score = hover_score(params, factory, SELECTION_SEEDS[:job.selection_trials])
    returns, lengths = result.checkpoint["finished_returns"], result.checkpoint["finished_lengths"]
    period_s = cfg.control_substeps * params.timestep_s
    figures = {"reached": score["reached"], "of": score["of"], "left_cube": score["left_cube"],
               "median_final_m": score["median_final_m"], "p95_final_m": score["p95_final_m"],
               "episode_reward": round(float(np.mean(returns)), 3) if returns else float("nan"),
               "episode_s": round(float(np.mean(lengths)) * period_s, 2) if lengths else float("nan"),
               "steps": result.global_step, "seconds": round(result.seconds, 1),
               "resumed_from_step": int(resume["global_step"]) if resume is not None else 0}
    return figures, result.checkpoint


def sweep_trial(config: dict, job: TrialJob) -> None:
    """Tune's function trainable: resume from the trial's last checkpoint if it has one,
    report a checkpoint every `job.checkpoint_every` updates, and the figures at the end."""
    from ray import tune

    trial = config["trial"]
    resume = None
    checkpoint = tune.get_checkpoint()
    if checkpoint is not None:
        with checkpoint.as_directory() as folder:
            resume = load_checkpoint(Path(folder) / "checkpoint.pt")

    def report(state: dict) -> None:
        with tempfile.TemporaryDirectory() as folder:
            save_checkpoint(Path(folder) / "checkpoint.pt", state)
            tune.report({"global_step": state["global_step"], "final": False},
                        checkpoint=tune.Checkpoint.from_directory(folder))

    with tempfile.TemporaryDirectory() as folder:
        figures, final = trial_figures(job, trial["values"], trial["seed"], resume, report, Path(folder) / "policy.npz")
        save_checkpoint(Path(folder) / "checkpoint.pt", final)
        tune.report({**figures, "final": True}, checkpoint=tune.Checkpoint.from_directory(folder))


# -- the sweep (the driver) -----------------------------------------------------------------

@dataclasses.dataclass
class SweepResult:
    rows: list[dict]               # one per finished trial, by setting and seed
    summary: list[dict]            # one per setting
    best: dict                     # the best setting's summary row
    failed: list[str]              # trials that did not finish: an error, or the sweep stopped


def run_sweep(spec: SweepSpec, out: Path, fanout, *, command: str = "", log: Callable[[str], None] = print,
              physics_threads: int | None = None) -> SweepResult:
    """Every trial of `spec` on Ray Tune over `fanout`; the tables, policies and best.yaml into `out`.
    `physics_threads` is each trial's, as `vectorpilot train --physics-threads` takes it."""
    out = out.resolve()
    fanout.connect()
    out.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")  # no TensorBoard, JSON or CSV logger files
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # with verbose=0: no experiment banner either
    import logging

    from ray import tune

    for name in ("ray.tune", "ray.train", "ray.air"):
        logging.getLogger(name).setLevel(logging.ERROR)
    trials = spec.trials()
    labels = {t["index"]: f"setting{t['setting']}-seed{t['seed']}" for t in trials}
    storage = out / "tune"
    shutil.rmtree(storage / "sweep", ignore_errors=True)  # a sweep writes over the one before it in OUT
    job = TrialJob(base=spec.base, vehicle=spec.vehicle, selection_trials=spec.selection_trials,
                   checkpoint_every=spec.checkpoint_every, physics_threads=physics_threads)
    tuner = tune.Tuner(
        tune.with_resources(tune.with_parameters(sweep_trial, job=job), {"cpu": 1}),
        param_space={"trial": tune.grid_search(trials)},
        tune_config=tune.TuneConfig(max_concurrent_trials=fanout.workers,
                                    trial_name_creator=functools.partial(_trial_name, labels),
                                    trial_dirname_creator=functools.partial(_trial_name, labels)),
        run_config=tune.RunConfig(name="sweep", storage_path=str(storage), verbose=0,
                                  failure_config=tune.FailureConfig(max_failures=spec.max_failures),
                                  checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
                                  callbacks=[progress_callback(labels, log)]))
    grid = tuner.fit()
    rows, failed = {}, []
    policies = out / "policies"
    policies.mkdir(exist_ok=True)
    for result in grid:
        if not result.config:   # never started (the sweep was stopped)
            continue
        trial = result.config["trial"]
        if result.error is not None or not (result.metrics or {}).get("final"):
            failed.append(labels[trial["index"]])
            continue
        rows[trial["index"]] = {"trial": labels[trial["index"]], "setting": trial["setting"], **trial["values"],
                                "seed": trial["seed"], **{k: result.metrics[k] for k in FIGURES}}
        with result.checkpoint.as_directory() as folder:
            shutil.copyfile(Path(folder) / "policy.npz", policies / f"{labels[trial['index']]}.npz")
    ordered = sorted(rows.values(), key=lambda r: (r["setting"], r["seed"]))
    summary = summarise(spec, ordered)
    if not summary:
        raise SweepError(f"{spec.path}: no trial finished ({', '.join(failed)})")
    best = choose_best(summary)
    write_tables(spec, ordered, summary, best, failed, out, command)
    write_best(spec, best, out / "best.yaml")
    return SweepResult(rows=ordered, summary=summary, best=best, failed=failed)


def _trial_name(labels: dict, trial) -> str:
    return labels[trial.config["trial"]["index"]]


def summarise(spec: SweepSpec, rows: list[dict]) -> list[dict]:
    """Per setting, over its seeds: mean starts reached (and the range), mean median and p95
    final error, mean episode reward and episode duration."""
    summary = []
    for index, setting in enumerate(spec.settings):
        mine = [r for r in rows if r["setting"] == index]
        if not mine:
            continue
        reached = [r["reached"] for r in mine]
        summary.append({"setting": index, **setting, "seeds": len(mine), "of": mine[0]["of"],
                        "reached_mean": statistics.fmean(reached), "reached_min": min(reached), "reached_max": max(reached),
                        "median_final_m": _mean(r["median_final_m"] for r in mine),
                        "p95_final_m": _mean(r["p95_final_m"] for r in mine),
                        "episode_reward": _mean(r["episode_reward"] for r in mine),
                        "episode_s": _mean(r["episode_s"] for r in mine)})
    return summary


def _mean(values) -> float:
    values = [v for v in values if not math.isnan(v)]
    return statistics.fmean(values) if values else float("nan")


def choose_best(summary: list[dict]) -> dict:
    """Most selection starts reached, averaged over seeds; ties: the lower median error, then the first setting."""
    def key(row):
        error = row["median_final_m"]
        return (-row["reached_mean"], math.inf if math.isnan(error) else error, row["setting"])
    return min(summary, key=key)


def write_tables(spec: SweepSpec, rows: list[dict], summary: list[dict], best: dict, failed: list[str], out: Path,
                 command: str) -> None:
    columns = ["trial", "setting", *spec.keys, "seed", *FIGURES]
    with (out / "sweep.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    lines = [f"# Sweep `{spec.name}`", ""]
    if command:
        lines += [f"`{command}`", ""]
    lines += [f"Base recipe `{spec.base_name}`, {spec.vehicle}, {spec.base.total_steps:,} steps per trial, "
              f"{len(spec.settings)} settings x {len(spec.seeds)} seeds; hover score on the first "
              f"{spec.selection_trials} selection starts (reached: within 0.2 m inside 1500 steps; final error of "
              "the starts that stayed in the cube).", "", "## Trials", "",
              trials_table(spec, rows),
              "", "## Settings over seeds", "",
              summary_table(spec, summary), "",
              f"Best: setting {best['setting']} ({describe(spec.settings[best['setting']])}): "
              f"{best['reached_mean']:.1f} of {best['of']} starts reached on average over {best['seeds']} seeds, "
              f"median final error {_fmt(best['median_final_m'])} m; written as `best.yaml`."]
    if failed:
        lines += ["", f"Unfinished trials (failed, or the sweep was stopped): {', '.join(failed)}."]
    (out / "sweep.md").write_text("\n".join(lines) + "\n")


def trials_table(spec: SweepSpec, rows: list[dict]) -> str:
    return markdown_table(["trial", *spec.keys, "seed", "reached", "left cube", "median final m", "p95 final m",
                           "episode reward", "episode s", "steps", "seconds"],
                          [[r["trial"], *[r[k] for k in spec.keys], r["seed"], f"{r['reached']}/{r['of']}", r["left_cube"],
                            _fmt(r["median_final_m"]), _fmt(r["p95_final_m"]), _fmt(r["episode_reward"], 1),
                            _fmt(r["episode_s"], 2), f"{r['steps']:,}", _fmt(r["seconds"], 0)] for r in rows])


def summary_table(spec: SweepSpec, summary: list[dict]) -> str:
    return markdown_table(["setting", *spec.keys, "seeds", "reached (mean, min-max)", "median final m", "p95 final m",
                           "episode reward", "episode s"],
                          [[s["setting"], *[s[k] for k in spec.keys], s["seeds"],
                            f"{s['reached_mean']:.1f} ({s['reached_min']}-{s['reached_max']}) of {s['of']}",
                            _fmt(s["median_final_m"]), _fmt(s["p95_final_m"]), _fmt(s["episode_reward"], 1),
                            _fmt(s["episode_s"], 2)]
                           for s in summary])


def markdown_table(header: list[str], rows: list[list]) -> str:
    lines = [f"| {' | '.join(map(str, header))} |", f"|{'---|' * len(header)}"]
    lines += [f"| {' | '.join(map(str, row))} |" for row in rows]
    return "\n".join(lines)


def _fmt(value: float, digits: int = 3) -> str:
    return "nan" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def best_config(spec: SweepSpec, best: dict) -> PPOConfig:
    return spec.config(spec.settings[best["setting"]])


def write_best(spec: SweepSpec, best: dict, path: Path) -> Path:
    """The best setting as a complete PPO YAML (every PPOConfig field), for `vectorpilot train --config`."""
    cfg = best_config(spec, best)
    header = (f"# vectorpilot sweep {spec.name}: setting {best['setting']} ({describe(spec.settings[best['setting']])}) "
              f"on base {spec.base_name},\n# {best['reached_mean']:.1f} of {best['of']} selection starts reached "
              f"on average over {best['seeds']} seeds.\n")
    path.write_text(header + yaml.safe_dump(_plain(dataclasses.asdict(cfg)), sort_keys=False))
    return path


def _plain(value):
    """Tuples as YAML lists, recursively."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _progress_class():
    from ray import tune

    class Progress(tune.Callback):
        """One line per finished, restarted or failed trial."""

        def __init__(self, labels: dict, log: Callable[[str], None]):
            self.labels, self.log, self.done = labels, log, 0

        def _name(self, trial) -> str:
            return self.labels[trial.config["trial"]["index"]]

        def on_trial_complete(self, iteration, trials, trial, **info):
            self.done += 1
            r = trial.last_result or {}
            if r.get("final"):
                self.log(f"sweep: {self.done}/{len(self.labels)} {self._name(trial)}: reached {r['reached']}/{r['of']}, "
                         f"median {_fmt(r['median_final_m'])} m, episode reward {_fmt(r['episode_reward'], 1)} "
                         f"({_fmt(r['episode_s'], 2)} s), "
                         f"{_fmt(r['seconds'], 0)} s" + (f" (resumed at step {r['resumed_from_step']:,})"
                                                         if r["resumed_from_step"] else ""))

        def on_trial_recover(self, iteration, trials, trial, **info):
            self.log(f"sweep: {self._name(trial)}: its worker was lost; resuming from its last checkpoint")

        def on_trial_error(self, iteration, trials, trial, **info):
            self.done += 1
            self.log(f"sweep: {self.done}/{len(self.labels)} {self._name(trial)}: failed")

    return Progress


def progress_callback(labels: dict, log: Callable[[str], None]):
    """A Tune callback (Tune is imported only when a sweep runs)."""
    return _progress_class()(labels, log)
