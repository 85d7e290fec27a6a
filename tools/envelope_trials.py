"""Where each controller recovers, beyond the supervisor's envelope: seeded hover trials of the
policy and the PID alone (no supervisor between them and the vehicle) from starts faster than
the training's, in ideal conditions and through the flight conditions (a 30 ms link, 3 control
periods, on the sensor estimator's noise).

    python tools/envelope_trials.py [--vehicle V] [--trials 200] [--starts 1:1,3:6,4.5:10]

Each start class is SPEED:RATE, the largest start speed (m/s) and body rate (rad/s), drawn as the
training draws them (uniform in [0, max], random direction), with the training's positions,
attitudes and tilts. The supervisor hands the flight to the PID beyond 3 m/s or 6 rad/s
(`autopilot.supervisor.Envelope`); a start class the policy recovers as often as the PID is one the
envelope could trust it with. Identical starts for both controllers (`learn.trials`).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools

from autopilot.control import make_controller
from learn.evaluate import distance_text, hover_score
from learn.task import HoverTask
from learn.trials import TrialConditions
from vectorpilot.fanout import FanOut
from vectorpilot.vehicle import VEHICLES, load_vehicle


def start_classes(text: str) -> list[tuple[float, float]]:
    try:
        return [(float(speed), float(rate)) for speed, rate in (part.split(":") for part in text.split(","))]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected SPEED:RATE[,SPEED:RATE...], e.g. 1:1,4.5:10") from None


def score(params, task: HoverTask, controller: str, trials: int, conditions: TrialConditions, fanout: FanOut) -> str:
    result = hover_score(params, functools.partial(make_controller, params, controller, None), range(trials), fanout,
                         conditions, task)
    return (f"{result['reached']}/{result['of']} (left {result['left_cube']}, "
            f"median of the rest {distance_text(result['median_final_m'])})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicle", choices=VEHICLES, action="append", help="repeatable (default both)")
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--starts", type=start_classes, default=start_classes("1:1,3:6,4.5:10"))
    args = parser.parse_args()
    print("| vehicle | starts up to | conditions | policy reached | PID reached |")
    print("|---|---|---|---|---|")
    with FanOut() as fanout:
        for vehicle in args.vehicle or VEHICLES:
            params = load_vehicle(vehicle)
            for speed, rate in args.starts:
                task = dataclasses.replace(HoverTask(), start_speed_max_mps=speed, start_rate_max_rads=rate)
                for name, conditions in (("ideal", TrialConditions()), ("30 ms, noise", TrialConditions.flight(30.0))):
                    cells = [score(params, task, c, args.trials, conditions, fanout) for c in ("policy", "pid")]
                    print(f"| {vehicle} | {speed:g} m/s, {rate:g} rad/s | {name} | {cells[0]} | {cells[1]} |", flush=True)


if __name__ == "__main__":
    main()
