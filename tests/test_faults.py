"""Faults and domain randomisation: the paper's servo fault, motor loss, wind; seeded and off by default."""

import numpy as np
import pytest

from sitl.faults import FaultConfig, Randomisation
from sitl.physics import VehicleBatch
from vectorpilot.config import ConfigError, from_mapping
from vectorpilot.vehicle import load_vehicle


def tiltrotor(faults=FaultConfig(), randomisation=Randomisation(), seed=0):
    vehicles = VehicleBatch(load_vehicle("tiltrotor"), 1, faults=faults, randomisation=randomisation,
                            contacts=False, rngs=[np.random.default_rng(seed)])
    vehicles.model.opt.gravity[:] = 0.0
    return vehicles


def test_faulty_servo_takes_a_new_command_with_probability_0_4():
    vehicles = tiltrotor(FaultConfig(faulty_servos=("front",)))
    hover = np.full((1, 4), vehicles.params.hover_thrust_n)
    taken, steps = 0, 5000
    for k in range(steps):
        command = np.full((1, 4), 0.001 * (k + 1))  # a new command every step
        vehicles.step(hover, command)
        taken += vehicles.held_tilt_rate[0, 0] == command[0, 0]
        np.testing.assert_array_equal(vehicles.held_tilt_rate[0, 1:], command[0, 1:])  # healthy servos follow
        if vehicles.held_tilt_rate[0, 0] != command[0, 0]:
            assert vehicles.held_tilt_rate[0, 0] < command[0, 0]  # it keeps an older command it accepted
    assert taken / steps == pytest.approx(0.4, abs=0.03)


def test_faulty_servo_keeps_executing_its_last_accepted_command():
    vehicles = tiltrotor(FaultConfig(faulty_servos=("left", "back", "right", "front"), servo_accept_probability=0.0))
    hover = np.full((1, 4), vehicles.params.hover_thrust_n)
    for _ in range(20):
        vehicles.step(hover, np.full((1, 4), 3.0))
    np.testing.assert_allclose(vehicles.tilt_rad, 0.0, atol=1e-9)  # never accepted anything: holds 0 rad/s


def test_servo_faults_are_reproducible_for_a_seed():
    def tilts(seed):
        vehicles = tiltrotor(FaultConfig(faulty_servos=("front", "right")), seed=seed)
        hover = np.full((1, 4), vehicles.params.hover_thrust_n)
        for k in range(50):
            vehicles.step(hover, np.full((1, 4), np.sin(0.3 * k)))
        return vehicles.tilt_rad.copy()
    np.testing.assert_array_equal(tilts(1), tilts(1))
    assert not np.array_equal(tilts(1), tilts(2))


@pytest.mark.parametrize("scale", [0.0, 0.5])
def test_motor_fault_scales_that_rotors_thrust(scale):
    params = load_vehicle("quadcopter")
    vehicles = VehicleBatch(params, 1, faults=FaultConfig(motor_thrust_scale=(1.0, scale, 1.0, 1.0)), contacts=False)
    for _ in range(100):
        vehicles.step(np.full((1, 4), 8.0))
    np.testing.assert_allclose(vehicles.rotor_thrust_n[0], [8.0, 8.0 * scale, 8.0, 8.0], atol=1e-3)


def test_wind_pushes_the_vehicle_downwind():
    vehicles = tiltrotor(FaultConfig(wind_mean_n=(3.0, 0.0, 0.0)))
    hover = np.zeros((1, 4))
    for _ in range(100):
        vehicles.step(hover, np.zeros((1, 4)))
    # 3 N on 1.5 kg for 1 s: 2 m/s^2 -> 1 m.
    assert vehicles.position_m[0, 0] == pytest.approx(1.0, rel=0.03)


def test_gusts_vary_with_the_configured_spread():
    vehicles = tiltrotor(FaultConfig(gust_std_n=2.0, gust_time_constant_s=0.1))
    winds = []
    for _ in range(3000):
        vehicles.step(np.zeros((1, 4)), np.zeros((1, 4)))
        winds.append(vehicles.wind_n[0].copy())
    assert np.std(winds) == pytest.approx(2.0, rel=0.2)


def test_randomisation_draws_within_its_ranges_and_is_off_by_default():
    params = load_vehicle("tiltrotor")
    assert not Randomisation().enabled
    nominal = VehicleBatch(params, 1, contacts=False)
    assert nominal.models[0].body_mass.sum() == pytest.approx(1.5)
    random = VehicleBatch(params, 8, contacts=False,
                          randomisation=Randomisation(mass_scale=(0.8, 1.2), motor_time_constant_scale=(0.5, 2.0),
                                                      thrust_gain_scale=(0.9, 1.1)),
                          rngs=[np.random.default_rng(i) for i in range(8)])
    masses = [m.body_mass.sum() for m in random.models]
    taus = [m.actuator_dynprm[0, 0] for m in random.models]
    assert all(1.2 <= m <= 1.8 for m in masses) and len(set(masses)) == 8
    assert all(0.025 <= t <= 0.1 for t in taus)
    assert np.all((random.thrust_gain >= 0.9) & (random.thrust_gain <= 1.1))
    assert nominal.models[0].body_mass.sum() == pytest.approx(1.5)  # the shared model was not touched


@pytest.mark.parametrize("mapping, message", [
    ({"faulty_servos": ["top"]}, "unknown servo 'top'"),
    ({"servo_accept_probability": 1.5}, "above the maximum"),
    ({"motor_thrust_scale": [1, 1, 1]}, "expected 4 values"),
    ({"wind": 3}, "unknown field 'wind'"),
])
def test_bad_fault_settings_are_rejected(mapping, message):
    with pytest.raises(ConfigError, match=message):
        from_mapping(FaultConfig, mapping)


def test_bad_randomisation_range_is_rejected():
    with pytest.raises(ConfigError, match="lower bound 1.2 exceeds upper bound 0.8"):
        from_mapping(Randomisation, {"mass_scale": [1.2, 0.8]})
