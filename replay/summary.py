"""What happened in a flight, from its log: timelines, mission progress, tracking, warnings."""

from __future__ import annotations

import dataclasses

import numpy as np

from vectorpilot.events import EventKind
from vectorpilot.flight_log import WARNING, FlightRecord


@dataclasses.dataclass
class FlightSummary:
    path: str
    vehicle: str
    metadata: dict
    ticks: int
    duration_s: float
    flight_s: float                                   # armed time
    modes: list[tuple[float, str]]                    # (time, mode) at every change
    controllers: list[tuple[float, str, str]]         # (time, controller, reason) at every switch
    controller_share: dict[str, float]
    reached: list[tuple[float, int]]                  # (time, item seq)
    mission_items: int
    finished: bool
    tracking_mean_m: float
    tracking_p95_m: float
    tracking_max_m: float
    deadline_misses: int
    warnings: list[tuple[float, str]]
    events_by_kind: dict[str, int]                    # how many events of each kind (`vectorpilot.events.EventKind`)
    complete: bool
    note: str

    @property
    def switches(self) -> int:
        return sum(1 for i in range(1, len(self.controllers)) if "idle" not in (self.controllers[i][1], self.controllers[i - 1][1]))


def summarise(record: FlightRecord) -> FlightSummary:
    ticks = record.topic("/tick")
    modes, controllers, flown, targets, armed_times, misses = [], [], [], [], [], 0
    counts: dict[str, int] = {}
    mode = controller = None
    for tick in ticks:
        t = tick["time_s"]
        if tick["mode"] != mode:
            mode = tick["mode"]
            modes.append((t, mode))
        who = tick["controller"]
        if who != controller:
            controller = who
            controllers.append((t, who, tick["reason"]))
        counts[who] = counts.get(who, 0) + 1
        if tick["armed"]:
            armed_times.append(t)
        if who != "idle" and tick["setpoint"] is not None:
            flown.append(tick["state"]["position_m"])
            targets.append(tick["setpoint"]["position_m"])
    errors = np.linalg.norm(np.subtract(flown, targets), axis=1) if flown else np.zeros(1)
    reached, warnings, kinds = [], [], {}
    for _topic, time_ns, event in [(t, n, m) for t, n, m in record.messages if t == "/events"]:
        kind, fields = event.get("kind", EventKind.NOTE.value), event.get("fields", {})
        kinds[kind] = kinds.get(kind, 0) + 1
        if kind == EventKind.ITEM_REACHED.value:
            reached.append((time_ns * 1e-9, fields["seq"]))
        elif kind == EventKind.CONTROLLER.value and fields.get("deadline_missed"):
            misses += 1
        if event["level"] >= WARNING:
            warnings.append((time_ns * 1e-9, event["message"]))
    missions = record.topic("/mission")
    flying = sum(n for c, n in counts.items() if c != "idle")
    share = {c: n / flying for c, n in counts.items() if c != "idle"} if flying else {}
    err = errors
    return FlightSummary(
        path=str(record.path), vehicle=record.metadata.get("vehicle", "?"), metadata=record.metadata, ticks=len(ticks),
        duration_s=(ticks[-1]["time_s"] - ticks[0]["time_s"]) if ticks else 0.0,
        flight_s=(armed_times[-1] - armed_times[0]) if armed_times else 0.0, modes=modes, controllers=controllers,
        controller_share=share, reached=reached, mission_items=len(missions[-1]["items"]) if missions else 0,
        finished=bool(ticks and ticks[-1]["mission"]["finished"]), tracking_mean_m=float(err.mean()),
        tracking_p95_m=float(np.percentile(err, 95)), tracking_max_m=float(err.max()), deadline_misses=misses,
        warnings=warnings, events_by_kind=kinds, complete=record.complete, note=record.note)


def format_summary(s: FlightSummary) -> str:
    lines = [f"log          {s.path}" + ("" if s.complete else "  (incomplete)"),
             f"vehicle      {s.vehicle}; controller {s.metadata.get('controller', '?')}, estimator "
             f"{s.metadata.get('estimator', 'truth')}, policy {s.metadata.get('policy', '?')}",
             f"faults       {s.metadata.get('sitl', 'not recorded')}",
             f"duration     {s.duration_s:.2f} s simulated, {s.ticks} ticks; armed {s.flight_s:.2f} s",
             f"mission      {len(s.reached)}/{s.mission_items} items reached" + (", finished" if s.finished else ""),
             ]
    lines += [f"  t {t:7.2f} s  reached item {seq}" for t, seq in s.reached]
    lines.append("modes        " + ", ".join(f"{mode} at {t:.2f} s" for t, mode in s.modes))
    lines.append("controllers  " + ", ".join(f"{c} {share:.0%}" for c, share in s.controller_share.items())
                 + f"; {s.switches} switches")
    lines += [f"  t {t:7.2f} s  {c}" + (f": {reason}" if reason else "") for t, c, reason in s.controllers]
    lines.append(f"tracking     |position - setpoint| mean {s.tracking_mean_m:.3f} m, p95 {s.tracking_p95_m:.3f} m, "
                 f"max {s.tracking_max_m:.3f} m")
    lines.append(f"deadlines    {s.deadline_misses} policy deadline misses (each hands over to the PID)")
    lines.append("events       " + (", ".join(f"{kind} {n}" for kind, n in sorted(s.events_by_kind.items())) or "none"))
    lines.append(f"warnings     {len(s.warnings)}")
    lines += [f"  t {t:7.2f} s  {text}" for t, text in s.warnings]
    if s.note:
        lines.append(f"note         {s.note}")
    return "\n".join(lines)


def compare(a: FlightSummary, b: FlightSummary) -> str:
    """The differences that matter for a regression, side by side."""
    rows = [("items reached", f"{len(a.reached)}/{a.mission_items}", f"{len(b.reached)}/{b.mission_items}"),
            ("finished", str(a.finished), str(b.finished)),
            ("time to complete (s)", f"{a.reached[-1][0]:.2f}" if a.reached else "-", f"{b.reached[-1][0]:.2f}" if b.reached else "-"),
            ("armed time (s)", f"{a.flight_s:.2f}", f"{b.flight_s:.2f}"),
            ("tracking mean (m)", f"{a.tracking_mean_m:.3f}", f"{b.tracking_mean_m:.3f}"),
            ("tracking p95 (m)", f"{a.tracking_p95_m:.3f}", f"{b.tracking_p95_m:.3f}"),
            ("tracking max (m)", f"{a.tracking_max_m:.3f}", f"{b.tracking_max_m:.3f}"),
            ("controller switches", str(a.switches), str(b.switches)),
            ("policy share", f"{a.controller_share.get('policy', 0):.0%}", f"{b.controller_share.get('policy', 0):.0%}"),
            ("deadline misses", str(a.deadline_misses), str(b.deadline_misses)),
            ("warnings", str(len(a.warnings)), str(len(b.warnings)))]
    width = max(len(r[0]) for r in rows)
    out = [f"{'':<{width}}  {'A':>12}  {'B':>12}", f"{'':<{width}}  {a.path[-12:]:>12}  {b.path[-12:]:>12}"]
    for name, x, y in rows:
        out.append(f"{name:<{width}}  {x:>12}  {y:>12}" + ("" if x == y else "   <- differs"))
    return "\n".join(out)
