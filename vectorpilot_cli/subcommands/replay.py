"""`vectorpilot replay LOG.mcap`: what happened in a flight, from its log.

Prints a summary (vehicle, duration, mode and controller timelines with every switch's
reason, mission items reached and when, tracking error, deadline misses, the simulator's
faults, warnings); `--plot DIR` and `--csv DIR` write figures and tables; `--stream
udp:HOST:PORT` re-sends the recorded telemetry live; `--resim` re-runs the logged commands
through the simulator and reports the divergence; `--ulog FILE.ulg` writes the flight as a PX4
ULog for Flight Review and PlotJuggler; `--compare A B` sets two flights side by side.
A truncated log (a crash) is read up to its last intact chunk, and says so.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("logs", nargs="+", metavar="LOG", help="an MCAP flight log (two with --compare)")
    parser.add_argument("--plot", metavar="DIR", help="write trajectory_3d.png and timeseries.png here")
    parser.add_argument("--csv", metavar="DIR", help="write one CSV per topic here")
    parser.add_argument("--stream", metavar="udp:HOST:PORT", help="re-send the recorded telemetry as MAVLink")
    parser.add_argument("--speed", type=float, default=1.0, help="with --stream: times the recorded pace (default 1)")
    parser.add_argument("--resim", action="store_true", help="re-simulate the logged commands and report the divergence")
    parser.add_argument("--ulog", metavar="FILE.ulg", help="write the flight as a PX4 ULog (Flight Review, PlotJuggler)")
    parser.add_argument("--compare", action="store_true", help="compare two logs")


def run(args: argparse.Namespace) -> int:
    from vectorpilot.flight_log import SUMMARY_TOPICS, LogError, load_log
    from replay.summary import compare, format_summary, summarise

    if args.compare and len(args.logs) != 2:
        print("replay --compare: needs exactly two logs", file=sys.stderr)
        return 2
    if not args.compare and len(args.logs) != 1:
        print("replay: one log at a time (or --compare A B)", file=sys.stderr)
        return 2
    try:
        topics = None if args.csv or args.stream else set(SUMMARY_TOPICS)  # decode only what is needed
        if topics is not None and args.ulog:
            from replay.ulog import TOPICS as ULOG_TOPICS

            topics |= ULOG_TOPICS
        records = [load_log(path, topics) for path in args.logs]
    except LogError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    for record in records:
        if record.note:
            print(f"replay: {record.note}", file=sys.stderr)
    if args.compare:
        print(compare(*(summarise(r) for r in records)))
        return 0
    record = records[0]
    print(format_summary(summarise(record)))
    if args.plot:
        from replay.plots import plot_flight_log

        for path in plot_flight_log(record, args.plot):
            print(f"plot         {path}")
    if args.csv:
        from replay.export import write_csv

        for path in write_csv(record, args.csv):
            print(f"csv          {path}")
    if args.ulog:
        from replay.ulog import ULogError, write_ulog
        from replay.ulog_format import ULogFormatError

        try:
            result = write_ulog(record, args.ulog)
        except (ULogError, ULogFormatError) as exc:
            print(f"replay --ulog: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:
            print(f"replay --ulog: {args.ulog}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        print(f"ulog         {result.path}: {result.bytes / 1e6:.2f} MB, {len(result.samples)} topics, "
              f"{result.parameters} parameters, {result.messages} logged messages")
        for note in result.notes:
            print(f"ulog         note: {note}")
    if args.resim:
        from replay.resim import resimulate

        result = resimulate(record)
        if result.note:
            print(f"resim        {result.note}")
        verdict = "identical" if result.identical else f"diverges from tick {result.first_difference_tick}"
        print(f"resim        {result.ticks} ticks re-simulated ({result.sitl_options or 'default simulator'}): {verdict}; "
              f"position error max {result.max_position_error_m:.3g} m, final {result.final_position_error_m:.3g} m")
    if args.stream:
        from replay.stream import parse_target, stream

        try:
            target = parse_target(args.stream)
        except ValueError as exc:
            print(f"replay --stream: {exc}", file=sys.stderr)
            return 2
        print(f"stream       to {target[0]}:{target[1]} at {args.speed:g}x ...", flush=True)
        print(f"stream       {stream(record, target, args.speed)} messages sent")
    return 0
