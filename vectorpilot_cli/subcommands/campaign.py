"""`vectorpilot campaign SPEC.yaml`: many SITL flights (mission x vehicle x faults x wind x seed)
on Ray, one lockstep sitl and autopilot pair per job; `campaign.csv` and `campaign.md` in --out,
and the folders of the failing cases (`vectorpilot_cli.campaign`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from vectorpilot import fanout
    from vectorpilot_cli.campaign import bundled_campaigns

    parser.add_argument("spec", help="a campaign YAML file, or a bundled campaign by name: "
                        f"{', '.join(bundled_campaigns())}")
    parser.add_argument("--out", default="out/campaign", help="folder for the tables and the failing cases' "
                        "folders (default out/campaign)")
    parser.add_argument("--keep-logs", action="store_true", help="keep every case's folder, not only the failing ones'")
    fanout.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from vectorpilot.fanout import from_arguments, machine_cpus
    from vectorpilot_cli.campaign import cases, load_spec, run_campaign, summary_lines, write_tables

    spec = load_spec(args.spec)
    out = Path(args.out)
    fanout = from_arguments(args, progress=True)
    size = args.workers or machine_cpus()
    workers = (f"{size} worker{'' if size == 1 else 's'} (embedded Ray)" if fanout.embedded
               else f"{f'{args.workers} workers of ' if args.workers else ''}the Ray cluster at {fanout.address}")
    count = len(cases(spec))
    with fanout:
        fanout.connect()   # an address that does not answer is one line before anything is printed
        print(f"campaign: {spec.path}: {count} flight{'' if count == 1 else 's'} on {workers}; tables and failing "
              f"cases in {out}", flush=True)
        result = run_campaign(spec, out, fanout, keep_logs=args.keep_logs)
    command = " ".join(["vectorpilot campaign", args.spec, f"--out={args.out}",
                        *(["--keep-logs"] if args.keep_logs else []),
                        *([f"--workers={args.workers}"] if args.workers else []),
                        *([f"--address={args.address}"] if args.address else [])])
    write_tables(result, out, command, workers)
    for line in summary_lines(result):
        print(line)
    for row in result.errors:
        print(f"campaign: no outcome for {row['case']}: {row['problem']}", file=sys.stderr)
    return 1 if result.errors else 0
