"""Which part of a hover start makes a policy lose it: the given starts of `vectorpilot hover
--trials` flown again with one part of the state changed (the servo tilts level, at rest, no
body rates, the body level, no heading error) and the rest as the seed draws it
(results/flight_task.md, "The thrown starts every policy loses", "The heading waits for the
body to come level").

    python tools/lost_start_parts.py [--vehicle tiltrotor] [--policy P] [--starts 25 93 98 123 126 139 156]
    python tools/lost_start_parts.py --yaw-level 0      # a policy shown the whole heading error at any tilt
    python tools/lost_start_parts.py --controller pid --thrust-cap 11.18   # the PID held to a policy's thrust

The change is made where the trials draw their starts (`learn.envs.sample_initial_state`), so
every other draw of a trial (its goal, its noise) stays the seed's. `--thrust-cap` clips every
rotor command at that many newtons: the paper's action scaling reaches only F_h + (F_max -
F_min) / 2 (11.18 N for the tilt-rotor), where the PID may command 15 N. `--yaw-level` is a
flight-task policy's `POL_YAW_LEVEL` (default the autopilot's).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import learn.envs
from autopilot.control import make_controller
from autopilot.control.trim import TrimSettings
from learn.task import HoverTask, sample_initial_state
from learn.trials import run_trial
from vectorpilot.rotations import euler_to_quat, matrix_to_euler, quat_to_matrix
from vectorpilot.vehicle import load_vehicle

CHANGES = {
    "none": {},
    "servo tilts level": {"tilt_rad": np.zeros(4)},
    "at rest (no speed)": {"velocity_mps": np.zeros(3)},
    "no body rates": {"angular_velocity_rads": np.zeros(3)},
    "body level": {"quaternion_wxyz": np.array([1.0, 0.0, 0.0, 0.0])},
    "no heading error (roll, pitch kept)": {"quaternion_wxyz": lambda quat: euler_to_quat(
        matrix_to_euler(quat_to_matrix(quat)) * np.array([1.0, 1.0, 0.0]))},
}


class ThrustCapped:
    """A controller whose rotor commands are clipped at `cap_n`."""

    def __init__(self, controller, cap_n: float):
        self.controller, self.cap_n = controller, cap_n

    def reset(self) -> None:
        self.controller.reset()

    def update(self, state, setpoint, dt):
        command = self.controller.update(state, setpoint, dt)
        return dataclasses.replace(command, thrust_n=np.minimum(command.thrust_n, self.cap_n))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicle", default="tiltrotor")
    parser.add_argument("--controller", choices=["policy", "pid"], default="policy")
    parser.add_argument("--policy", help="policy .npz or .onnx (default: the shipped one)")
    parser.add_argument("--thrust-cap", type=float, metavar="N", help="clip every rotor command at N newtons")
    parser.add_argument("--yaw-level", type=float, metavar="P", help="POL_YAW_LEVEL of a flight-task policy "
                        f"(default {TrimSettings().yaw_level_power:g}; 0: the whole heading error at any tilt)")
    parser.add_argument("--starts", type=int, nargs="+", default=[25, 93, 98, 123, 126, 139, 156])
    args = parser.parse_args()
    params = load_vehicle(args.vehicle)
    print("| start changed | lost starts |\n|---|---|")
    try:
        for name, change in CHANGES.items():
            def changed_start(task, rng, episode_index, has_tilt, _change=change):
                start = sample_initial_state(task, rng, episode_index, has_tilt)
                changed = {k: v(start[k]) if callable(v) else v for k, v in _change.items() if k != "tilt_rad" or has_tilt}
                return {**start, **changed}
            learn.envs.sample_initial_state = changed_start
            lost = [seed for seed in args.starts if not run_trial(params, HoverTask(), controller(params, args), seed).reached]
            print(f"| {name} | {', '.join(map(str, lost)) or 'none'} |")
    finally:
        learn.envs.sample_initial_state = sample_initial_state


def controller(params, args):
    trim = None if args.yaw_level is None else TrimSettings(yaw_level_power=args.yaw_level)
    made = make_controller(params, args.controller, args.policy, trim)
    return made if args.thrust_cap is None else ThrustCapped(made, args.thrust_cap)


if __name__ == "__main__":
    main()
