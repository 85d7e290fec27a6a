"""The MuJoCo models agree with Table 1 and equations (1)-(2) of the paper."""

import math

import mujoco
import numpy as np
import pytest

from sitl.faults import FaultConfig, Randomisation
from sitl.model import build_model, robot_file
from sitl.physics import VehicleBatch
from vectorpilot.config import ConfigError, load_yaml
from vectorpilot.rotations import quat_to_matrix, uniform_quaternion
from vectorpilot.vehicle import GRAVITY_MPS2, ROTORS, VehicleParams, load_vehicle

TILT = slice(7, 11)


def test_compiled_model_matches_table_1(params):
    model = build_model(params)
    core = model.body("core").id
    assert model.opt.timestep == pytest.approx(0.01)
    assert model.body_subtreemass[core] == pytest.approx(1.5)
    for rotor in ROTORS:
        assert np.linalg.norm(model.body(f"rotor_{rotor}").pos) == pytest.approx(0.13)
        thrust = model.actuator(f"thrust_{rotor}")
        assert tuple(thrust.ctrlrange) == pytest.approx((0.0, 15.0))
        assert thrust.dynprm[0] == pytest.approx(0.05)
        assert thrust.dyntype[0] == mujoco.mjtDyn.mjDYN_FILTEREXACT
        if params.has_tilt:
            assert tuple(model.joint(f"tilt_{rotor}").range) == pytest.approx((-math.pi / 3, math.pi / 3))
            servo = model.actuator(f"tilt_{rotor}")
            assert servo.ctrlrange[1] == pytest.approx(params.tilt_rate_max_rads)
    assert model.nu == (8 if params.has_tilt else 4)


def test_every_element_is_named(params):
    model = build_model(params)
    for kind, count in (("body", model.nbody), ("site", model.nsite), ("actuator", model.nu),
                        ("sensor", model.nsensor), ("geom", model.ngeom), ("joint", model.njnt)):
        names = [getattr(model, kind)(i).name for i in range(count)]
        assert all(names), f"unnamed {kind} in {names}"
    sensors = {model.sensor(i).name for i in range(model.nsensor)}
    assert {"gyro", "accelerometer", "orientation", "position", "velocity"} <= sensors


def test_mjcf_nominal_values_equal_the_default_yaml(params):
    """The MJCF file opened on its own (e.g. in MuJoCo's viewer) is the same vehicle."""
    raw = mujoco.MjModel.from_xml_path(str(robot_file(params)))
    built = build_model(params, scene=False)
    np.testing.assert_allclose(raw.body_mass, built.body_mass)
    np.testing.assert_allclose(raw.body_inertia, built.body_inertia)
    np.testing.assert_allclose(raw.body_pos, built.body_pos)
    np.testing.assert_allclose(raw.actuator_gear, built.actuator_gear)
    np.testing.assert_allclose(raw.actuator_ctrlrange, built.actuator_ctrlrange)
    np.testing.assert_allclose(raw.actuator_gainprm, built.actuator_gainprm)
    np.testing.assert_allclose(raw.jnt_range, built.jnt_range)
    np.testing.assert_allclose(raw.key_act, built.key_act)


def paper_accelerations(params, rot, omega, thrust, tilt, inertia):
    """Equations (1) and (2) of the paper, with the drag moment of rotor i taken as
    s_i (k_m/k_f) F_i along its thrust axis (s = spin direction)."""
    s, c = np.sin(tilt), np.cos(tilt)
    f1, f2, f3, f4 = thrust
    l, k = params.arm_length_m, params.drag_torque_ratio_m
    m1, m2, m3, m4 = (sign * k * f for sign, f in zip(params.spin_directions, thrust))
    force_body = np.array([f2 * s[1] + f4 * s[3], -f1 * s[0] - f3 * s[2], f1 * c[0] + f2 * c[1] + f3 * c[2] + f4 * c[3]])
    linear = rot @ force_body / params.mass_kg - np.array([0.0, 0.0, GRAVITY_MPS2])
    torque = np.array([
        l * (f2 * c[1] - f4 * c[3]) + m2 * s[1] + m4 * s[3],
        l * (f3 * c[2] - f1 * c[0]) - m1 * s[0] - m3 * s[2],
        l * (-f1 * s[0] - f2 * s[1] + f3 * s[2] + f4 * s[3]) + m1 * c[0] + m2 * c[1] + m3 * c[2] + m4 * c[3],
    ])
    angular = np.linalg.solve(inertia, torque - np.cross(omega, inertia @ omega))
    return linear, angular


def composite_inertia(model, data):
    """Inertia of all bodies about the vehicle's centre of mass, in the core's frame."""
    core = model.body("core").id
    rot_core = data.xmat[core].reshape(3, 3)
    com = data.subtree_com[core]
    total = np.zeros((3, 3))
    for b in range(1, model.nbody):
        r_body = rot_core.T @ data.ximat[b].reshape(3, 3)
        offset = rot_core.T @ (data.xipos[b] - com)
        total += r_body @ np.diag(model.body_inertia[b]) @ r_body.T
        total += model.body_mass[b] * (offset @ offset * np.eye(3) - np.outer(offset, offset))
    return total


def test_accelerations_agree_with_the_paper_equations(params):
    model = build_model(params, contacts=False)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for trial in range(50):
        mujoco.mj_resetData(model, data)
        quat = uniform_quaternion(rng.random(3))
        thrust = rng.uniform(0.0, 15.0, 4)
        tilt = rng.uniform(-math.pi / 3, math.pi / 3, 4) if params.has_tilt else np.zeros(4)
        omega = rng.uniform(-3.0, 3.0, 3)
        data.qpos[:3] = [0.0, 0.0, 5.0]
        data.qpos[3:7] = quat
        data.qvel[3:6] = omega
        if params.has_tilt:
            data.qpos[TILT] = tilt
        data.ctrl[:4] = thrust
        data.act[:4] = thrust  # the motors have settled: act = ctrl, so the force is the thrust
        mujoco.mj_forward(model, data)
        linear, angular = paper_accelerations(params, quat_to_matrix(quat), omega, thrust, tilt,
                                              composite_inertia(model, data))
        np.testing.assert_allclose(data.qacc[0:3], linear, atol=1e-6, err_msg=f"trial {trial}")
        # The tilt hinges let each rotor lag the core slightly (rotor inertia 2e-5 against a
        # 1e-3 servo armature); the rigid-body equations ignore that, to under 1%.
        np.testing.assert_allclose(data.qacc[3:6], angular, rtol=0.01, atol=0.02, err_msg=f"trial {trial}")


def thrust_wrench_map(params):
    """The 4x4 map from rotor thrusts to (total thrust, roll, pitch, yaw torque) read off MuJoCo."""
    model = build_model(params, contacts=False)
    data = mujoco.MjData(model)
    columns = []
    for i in range(4):
        mujoco.mj_resetData(model, data)
        data.qpos[2] = 5.0
        data.act[:4] = 0.0
        data.act[i] = data.ctrl[i] = 1.0
        mujoco.mj_forward(model, data)
        columns.append(np.concatenate([[data.qfrc_actuator[2]], data.qfrc_actuator[3:6]]))
    return np.array(columns).T


def test_quadcopter_thrust_map_has_full_rank():
    wrench = thrust_wrench_map(load_vehicle("quadcopter"))
    singular = np.linalg.svd(wrench, compute_uv=False)
    assert np.linalg.matrix_rank(wrench) == 4
    assert singular.min() > 0.04  # the yaw row: 2 x k_m/k_f = 0.05
    np.testing.assert_allclose(wrench[3], [-0.025, 0.025, -0.025, 0.025])


def test_printed_spin_signs_would_lose_yaw_authority():
    """Why the model departs from Eq. 2 as printed: front and back spinning opposite ways
    (the released code's signs) leave the yaw row a combination of roll and pitch."""
    with pytest.raises(ConfigError, match="uncontrollable"):
        VehicleParams(spin_directions=(-1, 1, 1, -1))


def test_motor_step_response_has_a_50_ms_time_constant(params):
    model = build_model(params, contacts=False)
    data = mujoco.MjData(model)
    data.qpos[2] = 5.0
    data.ctrl[:4] = 10.0
    forces = []
    for _ in range(30):
        mujoco.mj_step(model, data)
        forces.append(data.actuator_force[0])
    t = 0.01 * np.arange(1, 31)
    np.testing.assert_allclose(forces, 10.0 * (1.0 - np.exp(-t / 0.05)), atol=1e-9)
    assert forces[4] == pytest.approx(10.0 * (1.0 - math.exp(-1.0)))


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_tilts_stop_at_their_limits(direction):
    """Full-rate commands into the end stops: the servo stops each tilt at +-pi/3."""
    params = load_vehicle("tiltrotor")
    vehicles = VehicleBatch(params, 1, contacts=False)
    vehicles.model.opt.gravity[:] = 0.0
    command = direction * params.tilt_rate_max_rads * np.array([[1.0, -1.0, 1.0, -1.0]])
    peak = 0.0
    for _ in range(100):
        vehicles.step(np.zeros((1, 4)), command)
        peak = max(peak, np.abs(vehicles.tilt_rad).max())
    assert peak <= math.pi / 3 + 0.02
    np.testing.assert_allclose(np.abs(vehicles.tilt_rad), math.pi / 3, atol=0.005)


def _flown(vehicles: VehicleBatch, steps: int, substeps: int = 2) -> list[np.ndarray]:
    """Fly `vehicles` on seeded commands around hover; the state after each step."""
    p, n = vehicles.params, vehicles.n
    rng = np.random.default_rng(3)
    states = []
    for _ in range(steps):
        thrust = p.hover_thrust_n * (1.0 + 0.3 * rng.uniform(-1, 1, (n, 4)))
        tilt = rng.uniform(-1, 1, (n, 4)) if p.has_tilt else None
        vehicles.step(thrust, tilt, substeps)
        states.append(np.concatenate([vehicles.qpos, vehicles.qvel, vehicles.act], axis=1))
    return states


def test_vehicles_stepped_together_move_exactly_as_each_stepped_alone(params):
    """Randomised airframes, a faulty servo and gusts: a batch is bit-identical to its vehicles one by one."""
    faults = FaultConfig(faulty_servos=("left",), gust_std_n=0.5)
    randomisation = Randomisation(mass_scale=(0.8, 1.2), motor_time_constant_scale=(0.7, 1.3), thrust_gain_scale=(0.9, 1.1))
    together = VehicleBatch(params, 3, faults=faults, randomisation=randomisation, contacts=False,
                            rngs=[np.random.default_rng(seed) for seed in range(3)])
    alone = [VehicleBatch(params, 1, faults=faults, randomisation=randomisation, contacts=False,
                          rngs=[np.random.default_rng(seed)]) for seed in range(3)]
    batch_states = _flown(together, 40)
    for i, vehicle in enumerate(alone):
        rng = np.random.default_rng(3)
        for step, batch_state in enumerate(batch_states):
            thrust = params.hover_thrust_n * (1.0 + 0.3 * rng.uniform(-1, 1, (3, 4)))
            tilt = rng.uniform(-1, 1, (3, 4)) if params.has_tilt else None
            vehicle.step(thrust[i:i + 1], None if tilt is None else tilt[i:i + 1], 2)
            state = np.concatenate([vehicle.qpos, vehicle.qvel, vehicle.act], axis=1)
            np.testing.assert_array_equal(state[0], batch_state[i], err_msg=f"vehicle {i}, step {step}")


def test_one_vehicle_steps_in_floats_exactly_as_a_batch_steps_it(params):
    """A lone vehicle with working servos takes its commands in Python floats (the simulator's
    path): past the rotor and servo limits and into the end stops, on a weak motor and a
    randomised thrust gain, it moves bit for bit as the same vehicle in a batch."""
    faults = FaultConfig(motor_thrust_scale=(1.0, 0.6, 1.0, 1.0))
    randomisation = Randomisation(thrust_gain_scale=(0.9, 1.1))
    together = VehicleBatch(params, 3, faults=faults, randomisation=randomisation, contacts=False,
                            rngs=[np.random.default_rng(seed) for seed in range(3)])
    alone = VehicleBatch(params, 1, faults=faults, randomisation=randomisation, contacts=False,
                         rngs=[np.random.default_rng(1)])
    rng = np.random.default_rng(5)
    for step in range(60):
        thrust = params.hover_thrust_n * (1.0 + 1.5 * rng.uniform(-1, 1, (3, 4)))   # below 0 and above the top
        thrust[0, step % 4] = -0.0
        tilt = 3.0 * params.tilt_rate_max_rads * rng.uniform(-1, 1, (3, 4)) if params.has_tilt else None
        if tilt is not None:
            tilt[:, :2] = [3.0 * params.tilt_rate_max_rads, -3.0 * params.tilt_rate_max_rads]   # into both end stops
        together.step(thrust, tilt, 2)
        alone.step(thrust[1:2], None if tilt is None else tilt[1:2], 2)
        np.testing.assert_array_equal(alone.ctrl[0], together.ctrl[1], err_msg=f"step {step}")
        np.testing.assert_array_equal(np.concatenate([alone.qpos[0], alone.qvel[0], alone.act[0]]),
                                      np.concatenate([together.qpos[1], together.qvel[1], together.act[1]]))
    if params.has_tilt:
        np.testing.assert_array_equal(alone.held_tilt_rate[0], together.held_tilt_rate[1])
        assert np.abs(alone.tilt_rad).max() > 0.9 * params.tilt_range_rad   # the end stops were reached


def test_a_heavier_randomised_airframe_sinks_on_the_thrust_that_holds_the_nominal_one(params):
    vehicles = VehicleBatch(params, 8, contacts=False, randomisation=Randomisation(mass_scale=(0.7, 1.3)))
    hover = np.full((8, 4), params.hover_thrust_n)
    for _ in range(50):
        vehicles.step(hover, np.zeros((8, 4)) if params.has_tilt else None)
    masses = np.array([m.body_mass.sum() for m in vehicles.models])
    climb = vehicles.velocity_mps[:, 2]
    assert np.all(np.sign(climb) == np.sign(params.mass_kg - masses)), (masses, climb)


def test_a_sensing_step_reads_what_mj_forward_reads_at_the_new_state(params):
    vehicles = VehicleBatch(params, 2)
    thrust = np.full((2, 4), params.hover_thrust_n * 1.2)
    tilt = np.full((2, 4), 0.5) if params.has_tilt else None
    for _ in range(5):
        vehicles.step(thrust, tilt, sense=True)
    data = mujoco.MjData(vehicles.model)
    data.qpos[:], data.qvel[:], data.act[:], data.ctrl[:] = vehicles.qpos[1], vehicles.qvel[1], vehicles.act[1], vehicles.ctrl[1]
    mujoco.mj_forward(vehicles.model, data)
    np.testing.assert_allclose(vehicles.sensordata[1], data.sensordata, rtol=1e-12, atol=1e-12)
    assert np.abs(vehicles.sensordata[1]).max() > 1.0


@pytest.mark.parametrize("n", [1, 2])
def test_a_command_that_is_not_finite_is_refused_before_it_reaches_the_rotors(n):
    vehicles = VehicleBatch(load_vehicle("tiltrotor"), n, contacts=False)
    before = vehicles.ctrl.copy()
    for bad in ("thrust", "tilt"):
        thrust, tilt = np.full((n, 4), 5.0), np.zeros((n, 4))
        (thrust if bad == "thrust" else tilt)[n - 1, 2] = np.nan
        with pytest.raises(ValueError, match="finite"):
            vehicles.step(thrust, tilt)
        np.testing.assert_array_equal(vehicles.ctrl, before)
    vehicles.step(np.full((n, 4), 5.0), np.zeros((n, 4)))
    assert np.all(np.isfinite(vehicles.qpos))


def test_tilt_servo_follows_its_rate_command():
    params = load_vehicle("tiltrotor")
    model = build_model(params, contacts=False)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    data.ctrl[4:8] = 1.0
    for _ in range(10):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qvel[6:10], 1.0, atol=0.02)


def test_hover_keyframe_holds_altitude(params):
    model = build_model(params)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    start = data.qpos[:3].copy()
    for _ in range(500):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qpos[:3], start, atol=1e-6)
    np.testing.assert_allclose(data.act[:4], params.hover_thrust_n)


def test_landed_keyframe_rests_on_the_ground(params):
    model = build_model(params)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("landed").id)
    for _ in range(200):
        mujoco.mj_step(model, data)
    assert abs(data.qpos[2] - 0.04) < 0.01
    assert np.abs(data.qvel[:6]).max() < 1e-3


@pytest.mark.parametrize("text, message", [
    ("kind: tiltrotor\nmass_kg: 1.5\nmas_kg: 2\n", "unknown field 'mas_kg'"),
    ("kind: tiltrotor\nmass_kg: -1\n", "mass_kg: -1 is below the minimum"),
    ("kind: tiltrotor\nmass_kg: heavy\n", "mass_kg: expected a number"),
    ("kind: tiltrotor\ncore_inertia_kgm2: [1, 2]\n", "core_inertia_kgm2: expected 3 values"),
    ("kind: hexacopter\n", "'hexacopter' is not one of"),
    ("kind: [tiltrotor\n", "not valid YAML"),
    ("kind: tiltrotor\nthrust_max_n: 3\n", "cannot lift"),
    ("- 1\n- 2\n", "expected a mapping"),
])
def test_bad_vehicle_yaml_is_rejected_naming_the_problem(tmp_path, text, message):
    path = tmp_path / "vehicle.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_yaml(VehicleParams, path)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_unknown_vehicle_name_is_rejected():
    with pytest.raises(ConfigError, match="unknown vehicle 'hexa'"):
        load_vehicle("hexa")
