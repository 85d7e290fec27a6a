"""Ship the policies `vectorpilot evaluate` chose: copy the quadcopter and Developmental-NN
actors of its policy seed into autopilot/policies/ and write manifest.json (configuration,
seed, steps, training time, commit, the evaluation's scores).

    python tools/ship_policies.py --runs runs/experiment --results results
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from learn.experiment import run_dirs  # noqa: E402

POLICIES = ROOT / "autopilot" / "policies"
HOVER_TASK = {"quadcopter": "HoverTask(): goal (0,0,5), start within 1 m, attitudes +-pi/3",
              "tiltrotor": "HoverTask(): goal (0,0,5), start within 1 m, attitudes and tilts +-pi/3"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=ROOT / "runs" / "experiment")
    parser.add_argument("--results", type=Path, default=ROOT / "results")
    args = parser.parse_args()
    summary = json.loads((args.results / "summary.json").read_text())
    experiment = json.loads((args.runs / "experiment.json").read_text())
    seed = summary["policy_seed"]
    run = next(r for r in experiment["runs"] if r["seed"] == seed and r["method"] == "developmental")
    dirs = run_dirs(args.runs, seed)
    manifest = {"made_by": f"vectorpilot experiment (config {experiment['config']}), then `{summary['command']}`; "
                           f"seed {seed} chosen by evaluate on its selection starts",
                "commit": summary["commit"], "config": experiment["config"], "settings": experiment["settings"],
                "policies": {}}
    for vehicle, key, seconds in (("quadcopter", "quadcopter", run["quad_seconds"]),
                                  ("tiltrotor", "developmental", run["tilt_seconds"])):
        target = POLICIES / f"{vehicle}.npz"
        shutil.copyfile(dirs[key] / "policy.npz", target)
        hover = next(h for h in summary["hover"] if h["seed"] == seed and h["vehicle"] == vehicle)
        entry = {"file": target.name, "sha256": hashlib.sha256(target.read_bytes()).hexdigest(), "seed": seed,
                 "steps": experiment["settings"]["total_steps"], "train_seconds": round(seconds, 1),
                 "hover_200_trials": {"reached_0.2m": hover["report_reached"], "of": hover["report_of"],
                                      "left_the_cube": hover["report_left_cube"],
                                      "median_final_distance_m": round(hover["report_median_final_m"], 3),
                                      "selection_reached": hover["selection_reached"], "task": HOVER_TASK[vehicle]}}
        if vehicle == "tiltrotor":
            entry["method"] = "Developmental-NN"
            entry["fault_ablation_100_trials"] = summary["ablation"]["Developmental-NN"]
        manifest["policies"][vehicle] = entry
    (POLICIES / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    print(f"shipped seed {seed}: " + ", ".join(f"{v} {e['hover_200_trials']['reached_0.2m']}/200"
                                               for v, e in manifest["policies"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
