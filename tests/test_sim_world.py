"""The simulator's world in-process, with no link: seeded, faults on time, gusts in their window, GPS at its rate."""

import numpy as np
import pytest

from sitl.faults import FaultConfig, ScriptedGust
from sitl.sensors import SensorModel, SensorNoise
from sitl.world import SimWorld
from vectorpilot.environment import EARTH_FIELD_ENU_GAUSS, pressure_hpa
from vectorpilot.messages import NO_TILT, ActuatorCommand
from vectorpilot.rotations import quat_to_matrix
from vectorpilot.vehicle import load_vehicle


def climb(params, scale: float = 1.2) -> ActuatorCommand:
    tilt = np.zeros(4) if params.has_tilt else NO_TILT
    return ActuatorCommand(thrust_n=np.full(4, params.hover_thrust_n * scale), tilt_rate_rads=tilt)


def fly(world: SimWorld, seconds: float, command: ActuatorCommand | None = None):
    """Step `world` for `seconds` on `command` (the world's own climb by default); its frames and GPS fixes."""
    world.apply(command or climb(world.params))
    frames, fixes = [], []
    for _ in range(int(round(seconds * 1e6 / world.period_usec))):
        frame = world.frame()
        frames.append(frame)
        fix = world.gps_fix(frame)
        if fix is not None:
            fixes.append(fix)
        world.step()
    return frames, fixes


def noisy_faulty_tiltrotor(seed: int) -> SimWorld:
    return SimWorld(load_vehicle("tiltrotor"), seed=seed, noise=SensorNoise.typical(),
                    faults=FaultConfig(faulty_servos=("front",), gust_std_n=2.0))


def test_a_seeded_world_flies_and_reads_its_sensors_the_same_every_time():
    def flown(seed):
        world = noisy_faulty_tiltrotor(seed)
        command = ActuatorCommand(thrust_n=np.full(4, world.params.hover_thrust_n * 1.2), tilt_rate_rads=np.full(4, 0.5))
        frames, fixes = fly(world, 1.0, command)
        return (np.array([np.concatenate([f.state.position_m, f.state.tilt_rad, f.specific_force_mps2, f.angular_rate_rads,
                                          f.magnetic_field_gauss, [f.pressure_hpa]]) for f in frames]),
                np.array([fix.geodetic for fix in fixes]))
    first, again, other = flown(7), flown(7), flown(8)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    assert not np.array_equal(first[0], other[0]) and not np.array_equal(first[1], other[1])


def test_a_motor_fault_begins_at_its_time_and_not_before():
    params = load_vehicle("quadcopter")
    world = SimWorld(params, faults=FaultConfig(motor_thrust_scale=(1.0, 1.0, 0.0, 1.0), faults_from_s=0.5))
    frames, _ = fly(world, 1.0)
    thrust = np.array([f.state.rotor_thrust_n for f in frames])
    before, after = thrust[49], thrust[-1]   # the frames at 0.49 s and 0.99 s
    assert before[2] == pytest.approx(before[0]) and before[0] > 0.5 * params.hover_thrust_n
    assert after[2] < 0.05 * after[0]        # the back motor died at 0.5 s and spun down


def test_a_scripted_gust_pushes_only_during_its_window():
    params = load_vehicle("quadcopter")
    gust = ScriptedGust(start_s=0.5, duration_s=0.3, force_n=(4.0, 0.0, 0.0))
    calm, _ = fly(SimWorld(params), 1.2)
    gusted, _ = fly(SimWorld(params, gust=gust), 1.2)
    extra_speed = np.array([g.state.velocity_mps[0] - c.state.velocity_mps[0] for c, g in zip(calm, gusted)])
    assert np.all(extra_speed[:51] == 0.0)                       # nothing before the gust
    assert extra_speed[80] > 0.1                                 # pushed along x while it blew ...
    assert extra_speed[119] == pytest.approx(extra_speed[81], rel=0.05)  # ... and no more after it


def test_gps_comes_at_its_rate_and_without_noise_reads_the_true_position():
    world = SimWorld(load_vehicle("quadcopter"), gps_period_s=0.1)
    frames, fixes = fly(world, 1.0)
    assert [fix.time_usec for fix in fixes] == [100_000 * k for k in range(10)]
    truth = {f.time_usec: f.state.position_m for f in frames}
    for fix in fixes:
        np.testing.assert_allclose(world.origin.to_local(*fix.geodetic), truth[fix.time_usec], atol=1e-6)


def test_gps_noise_scatters_the_fix_by_its_standard_deviation():
    world = SimWorld(load_vehicle("quadcopter"), noise=SensorNoise(gps_m=0.5), gps_period_s=0.01)
    frames, fixes = fly(world, 2.0)
    errors = np.array([world.origin.to_local(*fix.geodetic) - f.state.position_m for f, fix in zip(frames, fixes)])
    assert len(fixes) == 200 and errors.std() == pytest.approx(0.5, rel=0.15)


def test_cut_motors_stops_the_thrust_the_last_command_asked_for():
    world = SimWorld(load_vehicle("tiltrotor"))
    assert not world.motors_running
    fly(world, 0.3)
    assert world.motors_running and world.frame().state.rotor_thrust_n.min() > 0.5 * world.params.hover_thrust_n
    world.cut_motors()
    assert not world.motors_running
    for _ in range(50):
        world.step()
    assert world.frame().state.rotor_thrust_n.max() < 0.05 * world.params.hover_thrust_n


@pytest.mark.parametrize("noise", [SensorNoise.typical(), SensorNoise(gyro_rads=0.01, baro_hpa=0.05), SensorNoise()])
def test_sensor_noise_is_the_stream_of_one_normal_draw_per_noisy_sensor_in_turn(noise):
    """Seeded flights recorded before stay valid: accelerometer, gyro, magnetometer, barometer,
    each drawn from the seeded generator only when its noise is on."""
    model = SensorModel(noise, np.random.default_rng(4), home_altitude_m=400.0)
    reference = np.random.default_rng(4)
    quat = np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    for k in range(20):
        force, rate, position = np.array([0.1, -0.2, 9.8 + k]), np.array([0.01 * k, 0.0, -0.3]), np.array([1.0, 2.0, 0.5 * k])
        reading = model.read(force, rate, quat, position)
        expected = []
        for value, std in ((force, noise.accel_mps2), (rate, noise.gyro_rads),
                           (quat_to_matrix(quat).T @ EARTH_FIELD_ENU_GAUSS, noise.mag_gauss),
                           (pressure_hpa(400.0 + position[2]), noise.baro_hpa)):
            expected.append(value + reference.normal(0.0, std, np.shape(value)) if std > 0 else value)
        np.testing.assert_array_equal(reading.specific_force_mps2, expected[0])
        np.testing.assert_array_equal(reading.angular_rate_rads, expected[1])
        np.testing.assert_array_equal(reading.magnetic_field_gauss, expected[2])
        assert reading.pressure_hpa == float(expected[3])
