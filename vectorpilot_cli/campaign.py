"""`vectorpilot campaign SPEC.yaml`: Monte-Carlo SITL flights (mission x vehicle x fault file x
wind x seed) fanned out on Ray, the way ArduPilot's autotest and PX4's failure-injection
suites are run, and a table of their outcomes.

Each case is one job on one CPU: `flight_bench.fly`, a lockstep `sitl` and `autopilot` pair on
free loopback ports of the worker that runs it (the two processes take turns and sleep while
the other works, `--spin-us 0`, so one CPU serves both), seeded by `sitl --seed`, with simulated time held from the moment the vehicle is ready to arm until the
mission starts and after its landed disarm (`fly` passes `autopilot --hold-on-ground` in lockstep), so its outcome depends neither on the number of
workers or where they run nor on how long the ground side took to set the flight up. A job carries what it flies as text (the mission, the fault file,
a vehicle file), flies in a scratch folder of its worker and returns plain data: its row and,
for a failing case (not completed, a failsafe, a process that died) or with `keep_logs`, the
bytes of its folder (flight log, both summaries, the processes' output), which the driver
writes under --out. So a cluster's nodes need vectorpilot installed and nothing shared: no
path of the driver's is read on a worker, and --out lives on the driver's machine only.

A spec (YAML; every key but `missions` optional):

    missions: [hover, square, my/mission.plan]  # bundled names (vectorpilot.missionfile) or files
    vehicles: [quadcopter, tiltrotor]           # or vehicle YAML files (default: both)
    faults: [none, stuck_tilt_servo]            # bundled fault files (vectorpilot/faults), files, none
    wind: [none, [2.0, 0.0, 0.0]]               # steady wind force FX, FY, FZ N (`sitl --wind`), none
    seeds: [0]                                  # the simulator's seeds (default [0])
    controller: policy                          # policy (default) or pid
    estimator: sensors                          # sensors (default, on typical sensor noise) or truth
    timeout_s: 120                              # simulated seconds per flight (default 120)

Paths are read relative to the working directory, as `vectorpilot fly` reads them. A wind
other than none replaces the fault file's steady wind. The timeout is simulated time (the
simulator stops serving there, `sitl --duration`), so whether a flight times out does not
depend on how loaded the machine is; a flight that hangs is stopped after
`wall_timeout_s(timeout_s)` of wall time.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import re
import shutil
import tempfile
import time
import traceback
from pathlib import Path


import vectorpilot
from vectorpilot.config import ConfigError, read_yaml
from vectorpilot.vehicle import VEHICLES
from vectorpilot_cli.flight_bench import Flight, cell, fly

PACKAGE = Path(vectorpilot.__file__).resolve().parent
BUNDLED_FAULTS = PACKAGE / "faults"
BUNDLED_CAMPAIGNS = PACKAGE / "campaigns"
NO_FAULTS = "none"
CALM = "none"
CONTROLLERS = ("policy", "pid")
ESTIMATORS = ("sensors", "truth")
WIND_LIMIT_N = 100.0     # sitl.faults.FaultConfig.wind_mean_n's bounds
SPEC_KEYS = ("missions", "vehicles", "faults", "wind", "seeds", "controller", "estimator", "timeout_s")

COLUMNS = ["case", "mission", "vehicle", "faults", "wind_n", "seed", "controller", "estimator", "completed", "reached",
           "failsafes", "simulated_s", "wall_s", "policy_share", "cross_track_p95_m", "heading_error_p95_deg",
           "landing_error_m", "touchdown_speed_mps", "deadline_misses", "problem", "failsafe_events", "log"]


def wall_timeout_s(timeout_s: float) -> float:
    """The wall-clock limit of a flight of `timeout_s` simulated: lockstep on a loaded machine
    may run slower than real time, far slower only when something hangs."""
    return 4 * timeout_s + 60


def bundled_faults() -> list[str]:
    return sorted(path.stem for path in BUNDLED_FAULTS.glob("*.yaml"))


def bundled_campaigns() -> list[str]:
    return sorted(path.stem for path in BUNDLED_CAMPAIGNS.glob("*.yaml"))


def _find_yaml(name: str, folder: Path, what: str, also: str = "") -> Path:
    """A file as given, else the bundled YAML of that name in `folder` (with or without .yaml)."""
    given = Path(name)
    if given.is_file():
        return given
    bundled = folder / f"{given.name.removesuffix('.yaml')}.yaml"
    if given.parent == Path(".") and bundled.is_file():
        return bundled
    names = ", ".join(sorted(path.stem for path in folder.glob("*.yaml")))
    raise ConfigError(f"{name}: no such file and no bundled {what} of that name (bundled: {names}{also})")


def find_campaign(name: str) -> Path:
    """A spec file as given, else the bundled campaign of that name."""
    return _find_yaml(name, BUNDLED_CAMPAIGNS, "campaign")


def find_faults(name: str) -> Path | None:
    """The fault file `name` stands for (None for `none`): a path as given, else a bundled one."""
    return None if name == NO_FAULTS else _find_yaml(name, BUNDLED_FAULTS, "fault file", ", or none")


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    path: str
    missions: tuple[str, ...]
    vehicles: tuple[str, ...] = VEHICLES
    faults: tuple[str, ...] = (NO_FAULTS,)
    wind: tuple[tuple[float, float, float] | None, ...] = (None,)
    seeds: tuple[int, ...] = (0,)
    controller: str = "policy"
    estimator: str = "sensors"
    timeout_s: float = 120.0


def load_spec(name: str) -> CampaignSpec:
    """Read and check a spec: every problem is one ConfigError naming the file, the key and the value."""
    path = find_campaign(name)
    mapping = read_yaml(path)
    if not isinstance(mapping, dict):
        raise ConfigError(f"{path}: expected a mapping of {', '.join(SPEC_KEYS)}")
    unknown = sorted(set(map(str, mapping)) - set(SPEC_KEYS))
    if unknown:
        raise ConfigError(f"{path}: unknown key {unknown[0]!r} (known: {', '.join(SPEC_KEYS)})")
    if "missions" not in mapping:
        raise ConfigError(f"{path}: missing key 'missions' (a list of bundled mission names or mission files)")
    values = {"path": str(path)}
    for key in ("missions", "vehicles", "faults", "wind", "seeds"):
        if key in mapping:
            items = mapping[key]
            if not isinstance(items, list) or not items:
                raise ConfigError(f"{path}: {key}: expected a non-empty list, got {items!r}")
            values[key] = tuple(_check_item(key, item, f"{path}: {key}") for item in items)
    for key, choices in (("controller", CONTROLLERS), ("estimator", ESTIMATORS)):
        if key in mapping and mapping[key] not in choices:
            raise ConfigError(f"{path}: {key}: {mapping[key]!r} is not one of {', '.join(choices)}")
        if key in mapping:
            values[key] = mapping[key]
    if "timeout_s" in mapping:
        timeout = mapping["timeout_s"]
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0 < timeout < math.inf:
            raise ConfigError(f"{path}: timeout_s: expected a positive number of seconds, got {timeout!r}")
        values["timeout_s"] = float(timeout)
    return CampaignSpec(**values)


def _check_item(key: str, item, where: str):
    from sitl.faults import SimulatorFaults
    from vectorpilot.config import load_yaml
    from vectorpilot.missionfile import MissionFileError, find_mission, load_mission
    from vectorpilot.vehicle import load_vehicle

    if key == "seeds":
        if isinstance(item, bool) or not isinstance(item, int) or item < 0:
            raise ConfigError(f"{where}: expected a non-negative integer seed, got {item!r}")
        return item
    if key == "wind":
        if item == CALM:
            return None
        if not isinstance(item, list) or len(item) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) <= WIND_LIMIT_N for v in item):
            raise ConfigError(f"{where}: expected none or [FX, FY, FZ] in N (each within +-{WIND_LIMIT_N:g}), got {item!r}")
        return tuple(float(v) for v in item)
    if not isinstance(item, str):
        raise ConfigError(f"{where}: expected a name or a file, got {item!r}")
    if key == "missions":
        try:
            load_mission(find_mission(item))
        except MissionFileError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    try:
        if key == "vehicles":
            load_vehicle(item)
        elif key == "faults" and (found := find_faults(item)) is not None:
            load_yaml(SimulatorFaults, found)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return item


@dataclasses.dataclass(frozen=True)
class CampaignCase:
    """One flight of a campaign, as a job: the spec's names for its table, the texts it flies."""

    index: int
    mission: str
    vehicle: str
    faults: str
    wind_n: tuple[float, float, float] | None
    seed: int
    controller: str
    estimator: str
    timeout_s: float
    mission_file: tuple[str, str]         # (suffix, text)
    faults_text: str | None
    vehicle_text: str | None              # a vehicle given as a file; None for a bundled vehicle

    @property
    def name(self) -> str:
        """The case's folder name: its number and what it flies."""
        wind = "calm" if self.wind_n is None else "wind" + "_".join(f"{v:g}" for v in self.wind_n)
        parts = [Path(self.mission).stem, Path(self.vehicle).stem, Path(self.faults).stem, wind, f"seed{self.seed}"]
        return f"{self.index:03d}_" + "_".join(re.sub(r"[^A-Za-z0-9.-]+", "-", part) for part in parts)

    def columns(self) -> dict:
        return {"case": self.name, "mission": self.mission, "vehicle": self.vehicle, "faults": self.faults,
                "wind_n": CALM if self.wind_n is None else ",".join(f"{v:g}" for v in self.wind_n), "seed": self.seed,
                "controller": self.controller, "estimator": self.estimator}

    def flight(self, folder: Path) -> Flight:
        """The flight, its inputs written into `folder`."""
        folder.mkdir(parents=True, exist_ok=True)
        suffix, text = self.mission_file
        (folder / f"mission{suffix}").write_text(text)
        sitl_args = [f"--duration={self.timeout_s:g}", "--spin-us=0"]
        if self.faults_text is not None:
            (folder / "faults.yaml").write_text(self.faults_text)
            sitl_args += ["--faults", str(folder / "faults.yaml")]
        if self.wind_n is not None:
            sitl_args.append("--wind=" + ",".join(f"{v:g}" for v in self.wind_n))
        vehicle = self.vehicle
        if self.vehicle_text is not None:
            (folder / "vehicle.yaml").write_text(self.vehicle_text)
            vehicle = str(folder / "vehicle.yaml")
        # Both processes sleep while the other works (no polling): a flight then takes one core, so as
        # many flights as cores run at full speed. `fly` holds simulated time until the mission starts
        # (lockstep), so the outcome does not depend on how quickly the ground side set the flight up.
        return Flight(str(folder / f"mission{suffix}"), vehicle, self.controller, self.estimator, None, self.seed,
                      tuple(sitl_args), ("--spin-us=0",))


def cases(spec: CampaignSpec) -> list[CampaignCase]:
    """The product of the spec's lists, numbered; every input read here, once."""
    from vectorpilot.missionfile import find_mission

    missions = {m: (path.suffix, path.read_text()) for m in spec.missions for path in [find_mission(m)]}
    faults = {f: (found.read_text() if (found := find_faults(f)) else None) for f in spec.faults}
    vehicles = {v: (None if v in VEHICLES else Path(v).read_text()) for v in spec.vehicles}
    product = itertools.product(spec.missions, spec.vehicles, spec.faults, spec.wind, spec.seeds)
    return [CampaignCase(i, m, v, f, w, s, spec.controller, spec.estimator, spec.timeout_s, missions[m], faults[f],
                         vehicles[v]) for i, (m, v, f, w, s) in enumerate(product)]


def failing(row: dict) -> bool:
    """Not completed, a failsafe, or anything that stopped the flight (a process that died)."""
    return not row["completed"] or bool(row.get("failsafes")) or bool(row["problem"])


def fly_case(case: CampaignCase, keep_log: bool) -> dict:
    """The job: fly `case` in a scratch folder; its row, and its folder's files (relative path ->
    bytes) when it fails or `keep_log`, else None. A flight that raised is a row with `error`."""
    with tempfile.TemporaryDirectory(prefix="vectorpilot-campaign-") as scratch:
        folder = Path(scratch) / case.name
        flight = case.flight(folder)
        started = time.monotonic()
        try:
            outcome = fly(flight, folder, wall_timeout_s(case.timeout_s))
            if not outcome["completed"] and (outcome.get("simulated_s") or 0) >= case.timeout_s - 0.05:
                outcome["problem"] = f"the mission did not complete within {case.timeout_s:g} s simulated"
        except Exception as exc:
            (folder / "error.txt").write_text(traceback.format_exc())
            outcome = {"completed": False, "problem": f"no outcome: {type(exc).__name__}: {exc} (see error.txt)",
                       "wall_s": time.monotonic() - started, "error": True}
        row = {**case.columns(), **outcome}
        files = None
        if keep_log or failing(row):
            files = {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*"))
                     if path.is_file()}
        return {"row": row, "files": files}


@dataclasses.dataclass
class CampaignResult:
    rows: list[dict]
    wall_s: float                    # the flights, from the first submitted to the last returned

    @property
    def flights_per_minute(self) -> float:
        return len(self.rows) * 60.0 / max(self.wall_s, 1e-9)

    @property
    def failures(self) -> list[dict]:
        return [row for row in self.rows if failing(row)]

    @property
    def errors(self) -> list[dict]:
        return [row for row in self.rows if row.get("error")]


def run_campaign(spec: CampaignSpec, out: Path, fanout, keep_logs: bool = False) -> CampaignResult:
    """Every case on `fanout` (a `vectorpilot.fanout.FanOut`); failing cases' folders (every
    case's with `keep_logs`) written under `out`, each row's `log` naming its folder."""
    jobs = cases(spec)
    fanout.connect()
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    results = fanout.map(fly_case, [(case, keep_logs) for case in jobs], label="flights")
    wall = time.monotonic() - started
    rows = []
    for case, result in zip(jobs, results):
        row, folder = result["row"], out / case.name
        if folder.is_dir():   # a previous campaign's, in the same --out
            shutil.rmtree(folder)
        if result["files"] is not None:
            for relative, data in result["files"].items():
                (folder / relative).parent.mkdir(parents=True, exist_ok=True)
                (folder / relative).write_bytes(data)
            row["log"] = str(folder)
        rows.append(row)
    return CampaignResult(rows, wall)


def _cell(value, digits: int = 2) -> str:
    """`flight_bench.cell`, with an empty field (a case that never ran) as n/a too."""
    return "n/a" if value == "" else cell(value, digits)


def write_tables(result: CampaignResult, out: Path, command: str, workers: str) -> str:
    """`campaign.csv` and `campaign.md` in `out`; returns the markdown."""
    with open(out / "campaign.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS} for r in result.rows)
    head = ["case", "mission", "vehicle", "faults", "wind N", "seed", "completed", "items", "failsafes", "simulated s",
            "wall s", "policy share", "cross-track p95 m", "landing error m", "touchdown m/s", "kept log"]
    lines = [f"Command: `{command}`", "",
             f"{len(result.rows)} flights on {workers} in {result.wall_s:.0f} s wall ({result.flights_per_minute:.1f} "
             f"flights per minute); {sum(bool(r['completed']) for r in result.rows)} completed, "
             f"{len(result.failures)} failing.", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result.rows:
        share = r.get("policy_share")
        cells = [r["case"][:3], r["mission"], r["vehicle"], r["faults"], r["wind_n"], str(r["seed"]),
                 _cell(r["completed"]), _cell(r.get("reached")), _cell(r.get("failsafes")),
                 _cell(r.get("simulated_s"), 1), _cell(r["wall_s"], 1), f"{share:.0%}" if share is not None else "n/a",
                 _cell(r.get("cross_track_p95_m"), 3), _cell(r.get("landing_error_m"), 3),
                 _cell(r.get("touchdown_speed_mps")), f"`{r['log']}`" if r.get("log") else ""]
        lines.append("| " + " | ".join(cells) + " |")
    problems = [f"- {r['case']}: " + "; ".join(filter(None, [r["problem"], r.get("failsafe_events")]))
                for r in result.rows if r["problem"] or r.get("failsafe_events")]
    table = "\n".join(lines + ([""] + problems if problems else [])) + "\n"
    (out / "campaign.md").write_text(table)
    return table


def summary_lines(result: CampaignResult) -> list[str]:
    """What the command prints at the end: the counts, then each failing case and its folder."""
    completed = sum(bool(r["completed"]) for r in result.rows)
    lines = [f"campaign: {len(result.rows)} cases, {completed} completed, {len(result.failures)} failing; "
             f"{result.wall_s:.0f} s wall, {result.flights_per_minute:.1f} flights per minute"]
    for r in result.failures:
        why = "; ".join(filter(None, [r["problem"], r.get("failsafe_events")])) or "not completed"
        lines.append(f"campaign: failing: {r['case']}: {why}; log in {r.get('log')}")
    return lines
