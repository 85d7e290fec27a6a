"""`vectorpilot model`: the vehicle's physical parameters, read back from the compiled MuJoCo model."""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from vectorpilot.vehicle import ROTORS, VEHICLES, load_vehicle


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle", default="tiltrotor", help=f"{' or '.join(VEHICLES)}, or a vehicle YAML file")


def run(args: argparse.Namespace) -> int:
    from sitl.model import build_model, scene_file

    params = load_vehicle(args.vehicle)
    model = build_model(params)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    mujoco.mj_forward(model, data)
    core = model.body("core").id
    thrust_ids = [model.actuator(f"thrust_{r}").id for r in ROTORS]
    rows = [
        ("model file", str(scene_file(params))),
        ("timestep", f"{model.opt.timestep:g} s"),
        ("total mass", f"{model.body_subtreemass[core]:.4f} kg"),
        ("arm length", f"{np.linalg.norm(model.body('rotor_front').pos):.4f} m"),
        ("thrust range", f"{model.actuator_ctrlrange[thrust_ids[0]][0]:g} to {model.actuator_ctrlrange[thrust_ids[0]][1]:g} N per rotor"),
        ("motor lag", f"{model.actuator_dynprm[thrust_ids[0]][0]:g} s (first order, dyntype filterexact)"),
        ("drag moment k_m/k_f", ", ".join(f"{r} {model.actuator_gear[i][5]:+g} m" for r, i in zip(ROTORS, thrust_ids))),
        ("hover thrust", f"{params.hover_thrust_n:.4f} N per rotor"),
        ("inertia (zero tilt)", " ".join(f"{v:.5f}" for v in params.inertia_kgm2) + " kg m^2"),
    ]
    if params.has_tilt:
        joint = model.joint("tilt_front").id
        servo = model.actuator("tilt_front").id
        rows += [
            ("tilt range", f"{model.jnt_range[joint][0]:+.4f} to {model.jnt_range[joint][1]:+.4f} rad"),
            ("tilt rate limit", f"{model.actuator_ctrlrange[servo][1]:.4f} rad/s (velocity servo, kv {model.actuator_gainprm[servo][0]:g})"),
        ]
    rows.append(("sensors", ", ".join(model.sensor(i).name for i in range(model.nsensor))))
    width = max(len(k) for k, _ in rows)
    print(f"{params.kind}")
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")
    return 0
