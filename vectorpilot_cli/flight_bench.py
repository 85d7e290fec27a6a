"""`vectorpilot bench flights`: the bundled missions flown through both processes over a grid of
conditions (clock, estimator, sim-link delay, gust), PID beside the shipped policy, with the
figures of `replay.flight_metrics` per case, written as a CSV and a markdown table.

Each case is one `vectorpilot fly` (the same procedure: upload, arm, start, follow the items
until the last is reached and the vehicle has landed, stop), its output in the case's folder.
`fly` here is that one flight and its outcome, which `vectorpilot campaign` fans out; the
benchmark flies its cases one after another, since it measures real-time behaviour that a
second flight beside it would disturb.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import itertools
import json
import math
import sys
import time
from pathlib import Path

from vectorpilot.events import EventKind
from vectorpilot.vehicle import VEHICLES

DEFAULT_GUST = "6,0.5,8,0,0"   # at 6 s, 0.5 s of 8 N east: 2.5 m/s of push on the 1.6 kg vehicles


@dataclasses.dataclass(frozen=True)
class Case:
    mission: str
    vehicle: str
    controller: str
    clock: str            # "lockstep" or "realtime"
    estimator: str        # "truth" or "sensors" (on typical sensor noise)
    delay_ms: float
    gust: bool

    @property
    def name(self) -> str:
        delay = f"{self.delay_ms:g}ms" if self.clock == "realtime" else "nodelay"
        return "_".join([self.mission, self.vehicle, self.controller, self.clock, self.estimator, delay,
                         "gust" if self.gust else "calm"])


COLUMNS = ["mission", "vehicle", "controller", "clock", "estimator", "delay_ms", "jitter_ms", "gust", "completed",
           "reached", "policy_share", "cross_track_p95_m", "heading_error_p95_deg", "touchdown_speed_mps",
           "landing_error_m", "deadline_misses", "late_frames", "simulated_s", "wall_s", "problem", "parameters"]


def _list(kind, choices=None):
    def parse(text: str) -> list:
        values = [kind(v) for v in text.split(",") if v]
        for value in values:
            if choices is not None and value not in choices:
                raise argparse.ArgumentTypeError(f"{value!r} is not one of {', '.join(map(str, choices))}")
        return values
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `flights` flags of `vectorpilot bench` (vehicles: its repeatable --vehicle)."""
    group = parser.add_argument_group("flights")
    group.add_argument("--missions", type=_list(str), default=["square"], metavar="M,...",
                       help="flights: bundled missions or mission files (default square)")
    group.add_argument("--controllers", type=_list(str, ("pid", "policy")), default=["pid", "policy"],
                       metavar="C,...", help="flights: pid, policy (default both)")
    group.add_argument("--clock", type=_list(str, ("lockstep", "realtime")), default=["lockstep", "realtime"],
                       metavar="C,...", help="flights: lockstep, realtime (default both)")
    group.add_argument("--estimators", type=_list(str, ("truth", "sensors")), default=["sensors"], metavar="E,...",
                       help="flights: truth, sensors (on --sensor-noise typical; default sensors)")
    group.add_argument("--delays-ms", type=_list(float), default=[0.0, 30.0], metavar="D,...",
                       help="flights: sim-link delays in real time (lockstep flies 0 only; default 0,30)")
    group.add_argument("--jitter-ms", type=float, default=2.0, help="flights: link jitter with a delay (default 2)")
    group.add_argument("--gusts", type=_list(str, ("off", "on")), default=["off"], metavar="G,...",
                       help=f"flights: off, on (on: sitl --gust {DEFAULT_GUST}; default off)")
    group.add_argument("--gust-spec", default=DEFAULT_GUST, metavar="T,DUR,FX,FY,FZ", help="flights: the gust")
    group.add_argument("--policy", help="flights: the policy file for the policy rows (default: the shipped one)")
    group.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                       help="flights: a ground parameter for every flight (repeatable; `autopilot --param`); "
                            "without, each flies the defaults")
    group.add_argument("--timeout", type=float, default=180.0, help="flights: wall seconds per flight (default 180)")
    group.add_argument("--out", default="out/bench_flights", help="flights: folder for the table, CSV and flights")


def grid(args: argparse.Namespace) -> list[Case]:
    """Every case the flags ask for; a delay applies to real time only (lockstep waits for every answer)."""
    cases = []
    for mission, vehicle, controller, clock, estimator, delay, gust in itertools.product(
            args.missions, args.vehicle or list(VEHICLES), args.controllers, args.clock, args.estimators,
            sorted(set(args.delays_ms)), args.gusts):
        if clock == "lockstep" and delay != min(args.delays_ms):
            continue
        cases.append(Case(mission, vehicle, controller, clock, estimator, delay if clock == "realtime" else 0.0,
                          gust == "on"))
    return cases


def case_flags(case: Case, jitter_ms: float, gust_spec: str) -> tuple[list[str], list[str]]:
    """The sitl and autopilot flags of a case."""
    sitl, pilot = [], []
    if case.clock == "realtime":
        sitl.append("--realtime")
        pilot.append("--realtime")
        if case.delay_ms > 0:
            sitl += [f"--delay-ms={case.delay_ms:g}", f"--jitter-ms={jitter_ms:g}"]
    if case.gust:
        sitl.append(f"--gust={gust_spec}")
    return sitl, pilot


@dataclasses.dataclass(frozen=True)
class Flight:
    """One mission flown as `vectorpilot fly` flies it: what both processes are told."""

    mission: str                            # a mission file, or a bundled mission's name
    vehicle: str                            # a bundled vehicle's name, or a vehicle YAML file
    controller: str = "policy"
    estimator: str = "sensors"              # `sensors` on typical sensor noise, as `fly` flies
    policy: str | None = None               # the policy file (default: the shipped one)
    seed: int = 0                           # the simulator's (`sitl --seed`)
    sitl_args: tuple[str, ...] = ()
    autopilot_args: tuple[str, ...] = ()


# Beside FLIGHT_FIGURES, every outcome has "completed", "problem" and "wall_s".
FLIGHT_FIGURES = ["reached", "policy_share", "cross_track_p95_m", "heading_error_p95_deg", "touchdown_speed_mps",
                  "landing_error_m", "failsafes", "failsafe_events", "deadline_misses", "late_frames", "simulated_s"]
FAILSAFE_KINDS = {EventKind.FAILSAFE.value, EventKind.ACTUATOR.value}   # the autopilot acting by itself


def fly(flight: Flight, folder: Path, timeout_s: float) -> dict:
    """Fly `flight` once in `folder` (its log, the processes' summaries and output, `fly.txt`) and
    return its outcome: `completed`, `problem` (why not, or what stopped it: empty when nothing
    did), `wall_s` and the FLIGHT_FIGURES, read from the log and the summaries (`failsafes`:
    how many failsafe and actuator-failure events, `failsafe_events` their sentences); only
    `completed`, `problem` and `wall_s` when the flight left no log."""
    from autopilot.navigator import NavigatorSettings
    from autopilot.summary import AutopilotSummary
    from replay.flight_metrics import log_metrics
    from sitl.summary import SimSummary
    from vectorpilot.flight_log import PARAMETERS_KEY, SUMMARY_TOPICS, LogError, load_log
    from vectorpilot_cli.harness import AUTOPILOT_SUMMARY
    from vectorpilot_cli.subcommands import fly as fly_command

    folder.mkdir(parents=True, exist_ok=True)
    # a flight flies the parameters its flags give: none stored by an earlier flight in the folder
    for stale in ("flight.mcap", AUTOPILOT_SUMMARY, "sitl_summary.json", "state/parameters.json"):
        (folder / stale).unlink(missing_ok=True)
    flags = argparse.Namespace(mission=flight.mission, vehicle=flight.vehicle, controller=flight.controller,
                               policy=flight.policy, estimator=flight.estimator, sensor_noise=None, seed=flight.seed,
                               out=str(folder), sitl_arg=list(flight.sitl_args), autopilot_arg=list(flight.autopilot_args),
                               timeout=timeout_s, foxglove=None)
    started = time.monotonic()
    with open(folder / "fly.txt", "w") as output, contextlib.redirect_stdout(output), contextlib.redirect_stderr(output):
        status = fly_command.run(flags)
    wall = time.monotonic() - started
    text = (folder / "fly.txt").read_text()
    problem = next((line.split("FAILED: ", 1)[1] for line in text.splitlines() if "FAILED: " in line), "")
    outcome = {"completed": False, "problem": problem, "wall_s": wall}
    summaries = [folder / AUTOPILOT_SUMMARY, folder / "sitl_summary.json"]
    if not (folder / "flight.mcap").is_file():
        return {**outcome, "problem": problem or f"no flight log in {folder} (see fly.txt)"}
    missing = [path.name for path in summaries if not path.is_file()]
    if missing:
        return {**outcome, "problem": problem or f"a process died: no {missing[0]} (see the process logs)"}
    record = load_log(folder / "flight.mcap", SUMMARY_TOPICS)
    parameters = json.loads(record.metadata.get(PARAMETERS_KEY, "{}"))
    if "RTL_RETURN_ALT" not in parameters:
        raise RuntimeError(f"{folder / 'flight.mcap'}: the log's parameters have no RTL_RETURN_ALT")
    try:
        metrics = log_metrics(record, NavigatorSettings().ground_height_m, parameters["RTL_RETURN_ALT"])
    except LogError as exc:
        return {**outcome, "problem": problem or str(exc)}
    pilot = AutopilotSummary.read(summaries[0])
    sim = SimSummary.read(summaries[1])
    ticks = pilot.ticks_by_controller
    flying = sum(n for who, n in ticks.items() if who != "idle")
    failsafes = [event["message"] for event in record.topic("/events") if event.get("kind") in FAILSAFE_KINDS]
    if metrics.disarmed and not metrics.completed:   # from the log: a watcher on the wall clock may miss a quick disarm
        problem = f"the vehicle disarmed after {metrics.reached} of {metrics.items} items"
    return {**outcome, "problem": problem, "completed": status == 0 and metrics.completed, "reached": f"{metrics.reached}/{metrics.items}",
            "policy_share": ticks.get("policy", 0) / flying if flying else 0.0,
            "cross_track_p95_m": metrics.cross_track_p95_m, "heading_error_p95_deg": metrics.heading_error_p95_deg,
            "touchdown_speed_mps": metrics.touchdown_speed_mps, "landing_error_m": metrics.landing_error_m,
            "failsafes": len(failsafes), "failsafe_events": "; ".join(failsafes), "deadline_misses": pilot.deadline_misses, "late_frames": sim.late_frames,
            "simulated_s": metrics.flown_until_s if metrics.flown_until_s is not None else pilot.time_s}


def fly_case(case: Case, folder: Path, jitter_ms: float, gust_spec: str, policy: str | None, timeout_s: float,
             parameters: tuple[str, ...] = ()) -> dict:
    """Fly one case of the grid, with the ground parameters `NAME=VALUE`, and return its row."""
    sitl_args, pilot_args = case_flags(case, jitter_ms, gust_spec)
    pilot_args += [f"--param={pair}" for pair in parameters]
    flight = Flight(case.mission, case.vehicle, case.controller, case.estimator, policy, 0, tuple(sitl_args),
                    tuple(pilot_args))
    return {**dataclasses.asdict(case), "jitter_ms": jitter_ms if case.delay_ms > 0 else 0.0,
            "parameters": " ".join(parameters), **fly(flight, folder, timeout_s)}


def cell(value, digits: int = 2) -> str:
    """A table cell: n/a for a missing figure, yes/no, floats to `digits`."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown(rows: list[dict], command: str) -> str:
    """The table people read: one row per case."""
    head = ["mission", "vehicle", "controller", "clock", "estimator", "delay ms", "gust", "completed", "items",
            "policy share", "cross-track p95 m", "heading p95 deg (hold ends)", "touchdown m/s", "landing error m",
            "deadline misses", "late frames", "simulated s", "wall s"]
    lines = [f"Command: `{command}`", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        delay = f"{r['delay_ms']:g} ± {r['jitter_ms']:g}" if r["delay_ms"] else "0"
        cells = [r["mission"], r["vehicle"], r["controller"], r["clock"], r["estimator"], delay,
                 "yes" if r["gust"] else "no", cell(r["completed"]), cell(r.get("reached")),
                 f"{r['policy_share']:.0%}" if r.get("policy_share") is not None else "n/a",
                 cell(r.get("cross_track_p95_m"), 3), cell(r.get("heading_error_p95_deg"), 1),
                 cell(r.get("touchdown_speed_mps")), cell(r.get("landing_error_m"), 3),
                 cell(r.get("deadline_misses")), cell(r.get("late_frames")), cell(r.get("simulated_s"), 1),
                 cell(r.get("wall_s"), 1)]
        lines.append("| " + " | ".join(cells) + " |")
    problems = [f"- {r['mission']} {r['vehicle']} {r['controller']} {r['clock']} {r['estimator']} "
                f"{r['delay_ms']:g} ms: {r['problem']}" for r in rows if r.get("problem")]
    return "\n".join(lines + ([""] + problems if problems else [])) + "\n"


def run(args: argparse.Namespace) -> int:
    from autopilot.control.policy import PolicyError
    from vectorpilot.config import ConfigError
    from vectorpilot.missionfile import MissionFileError, find_mission
    from vectorpilot_cli.subcommands.fly import check_policy_file

    try:
        for mission in args.missions:
            find_mission(mission)
        for vehicle in args.vehicle or VEHICLES:
            check_policy_file(args.policy if "policy" in args.controllers else None, vehicle)
        check_parameters(args.param, args.vehicle or VEHICLES)
    except (MissionFileError, PolicyError, ConfigError) as exc:
        print(f"bench flights: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    cases = grid(args)
    command = "vectorpilot bench flights " + " ".join(_flags_of(args))
    print(f"bench flights: {len(cases)} flights; folders, table and CSV in {out}", flush=True)
    rows = []
    for index, case in enumerate(cases, 1):
        row = fly_case(case, out / case.name, args.jitter_ms, args.gust_spec, args.policy, args.timeout, tuple(args.param))
        rows.append(row)
        print(f"[{index}/{len(cases)}] {case.name}: completed {cell(row['completed'])}, policy "
              f"{cell(row.get('policy_share'))}, cross-track p95 {cell(row.get('cross_track_p95_m'), 3)} m, "
              f"touchdown {cell(row.get('touchdown_speed_mps'))} m/s, landing error "
              f"{cell(row.get('landing_error_m'), 3)} m ({row['wall_s']:.0f} s){' ' + row['problem'] if row['problem'] else ''}",
              flush=True)
    with open(out / "flights.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS} for r in rows)
    table = markdown(rows, command)
    (out / "flights.md").write_text(table)
    print(table, end="")
    return 0 if all(r["completed"] for r in rows) else 1


def _flags_of(args: argparse.Namespace) -> list[str]:
    """The flags that reproduce this grid, for the table's command line."""
    flags = [f"--missions={','.join(args.missions)}", *(f"--vehicle={v}" for v in args.vehicle or []),
             f"--controllers={','.join(args.controllers)}", f"--clock={','.join(args.clock)}",
             f"--estimators={','.join(args.estimators)}", f"--gusts={','.join(args.gusts)}", f"--out={args.out}"]
    if "realtime" in args.clock:
        flags.append(f"--delays-ms={','.join(f'{d:g}' for d in args.delays_ms)}")
        if max(args.delays_ms, default=0) > 0:
            flags.append(f"--jitter-ms={args.jitter_ms:g}")
    if "on" in args.gusts:
        flags.append(f"--gust-spec={args.gust_spec}")
    if args.policy and "policy" in args.controllers:
        flags.append(f"--policy={args.policy}")
    return flags + [f"--param={pair}" for pair in args.param]


def check_parameters(pairs: list[str], vehicles) -> None:
    """Refuse a `--param` that no flight would take (an unknown name, a value out of range), before
    any flight: each autopilot would refuse it at start."""
    from autopilot.cli import parameter_values
    from autopilot.parameters import ParameterError, default_parameters
    from vectorpilot.config import ConfigError

    values = parameter_values(pairs)
    for vehicle in vehicles if values else ():
        table = default_parameters(vehicle)
        for name, value in values.items():
            try:
                table.checked(name, value)
            except ParameterError as exc:
                raise ConfigError(f"--param: {exc}") from None
