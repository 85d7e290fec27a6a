"""Compile a vehicle's MJCF with its YAML parameters applied (MjSpec edits, no string templating).

The MJCF files under models/ hold the structure and nominal values; the YAML holds the
numbers. `build_model` writes every YAML field into the spec, so the compiled model is
exactly what the YAML says (tests read the numbers back).
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from vectorpilot.vehicle import ROTORS, VehicleParams

MODEL_DIR = Path(__file__).parent / "models"
ROTOR_DIRECTIONS = {"front": (1.0, 0.0), "left": (0.0, 1.0), "back": (-1.0, 0.0), "right": (0.0, -1.0)}


def robot_file(params: VehicleParams) -> Path:
    return MODEL_DIR / f"{params.kind}.xml"


def scene_file(params: VehicleParams) -> Path:
    return MODEL_DIR / f"scene_{params.kind}.xml"


def build_spec(params: VehicleParams, *, scene: bool = True) -> mujoco.MjSpec:
    """The vehicle's MjSpec with every parameter of `params` applied."""
    spec = mujoco.MjSpec.from_file(str(scene_file(params) if scene else robot_file(params)))
    spec.option.timestep = params.timestep_s
    core = spec.body("core")
    core.mass = params.core_mass_kg
    core.inertia = list(params.core_inertia_kgm2)
    spec.geom("arm_x").size = [params.arm_length_m, 0.008, 0.005]
    spec.geom("arm_y").size = [0.008, params.arm_length_m, 0.005]
    hover = params.hover_thrust_n
    for i, rotor in enumerate(ROTORS):
        body = spec.body(f"rotor_{rotor}")
        dx, dy = ROTOR_DIRECTIONS[rotor]
        body.pos = [dx * params.arm_length_m, dy * params.arm_length_m, 0.0]
        body.mass = params.rotor_mass_kg
        body.inertia = list(params.rotor_inertia_kgm2)
        thrust = spec.actuator(f"thrust_{rotor}")
        thrust.ctrlrange = [params.thrust_min_n, params.thrust_max_n]
        thrust.dynprm[0] = params.motor_time_constant_s
        thrust.gear = [0, 0, 1, 0, 0, params.spin_directions[i] * params.drag_torque_ratio_m]
        if params.has_tilt:
            joint = spec.joint(f"tilt_{rotor}")
            joint.range = [-params.tilt_range_rad, params.tilt_range_rad]
            joint.armature = params.servo_armature_kgm2
            servo = spec.actuator(f"tilt_{rotor}")
            servo.ctrlrange = [-params.tilt_rate_max_rads, params.tilt_rate_max_rads]
            servo.gainprm[0] = params.servo_kv_nms
            servo.biasprm[2] = -params.servo_kv_nms
    n_tilt = 4 if params.has_tilt else 0
    for key in spec.keys:
        if key.name == "hover":
            key.act = [hover] * 4
            key.ctrl = [hover] * 4 + [0.0] * n_tilt
    return spec


def build_model(params: VehicleParams, *, contacts: bool = True, sensors: bool = True,
                scene: bool = True) -> mujoco.MjModel:
    """Compile the vehicle. The learning task turns contacts and sensors off: it never
    reaches the ground (episodes end inside the bound cube) and reads state, not sensors."""
    model = build_spec(params, scene=scene).compile()
    if not contacts:
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    if not sensors:
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    return model

