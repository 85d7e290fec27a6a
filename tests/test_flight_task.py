"""The flight task beside the paper's hover: the heading-frame observation with an action
history, the conditions drawn per episode (delay, noise, ground starts), and policy files
that carry what they observe into the autopilot."""

import dataclasses
import json
import math

import numpy as np
import pytest

from autopilot.control.pid import CascadedPID
from autopilot.control.policy import POLICY_DIR, NumpyActor, PolicyController, PolicyError
from autopilot.navigator import NavigatorSettings
from autopilot.supervisor import PID, POLICY, Envelope, Supervisor
from learn.envs import HoverBatch
from learn.export import export_policy
from learn.networks import QuadActor, TiltActor
from learn.ppo import PPOConfig, load_config, training_task
from learn.task import FlightConditions, HoverTask, reward_terms
from sitl.faults import FaultConfig, Randomisation
from vectorpilot.config import ConfigError, from_mapping
from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.observation import ObservationLayout, build_observation, heading_error_rad
from vectorpilot.rotations import euler_to_quat, quat_multiply, tilt_cosine
from vectorpilot.vehicle import load_vehicle

LAYOUT = ObservationLayout(heading_frame=True, action_history=3)


def batch(vehicle="quadcopter", n=4, **conditions):
    cond = FlightConditions(action_history=3, **conditions)
    b = HoverBatch(load_vehicle(vehicle), HoverTask(), n, FaultConfig(), Randomisation(), cond)
    for i in range(n):
        b.seed(i, 100 + i)
    b.reset_envs(range(n))
    return b


def test_the_flight_observation_is_the_same_whatever_heading_the_scene_is_turned_to():
    rng = np.random.default_rng(3)
    position, velocity, rates = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    quat = euler_to_quat(rng.normal(size=3) * 0.5)
    goal, history = np.array([0.5, -1.0, 4.0]), rng.uniform(-1, 1, (3, 8))
    base = build_observation(position, velocity, quat, rates, np.zeros(4), goal, layout=LAYOUT, goal_yaw_rad=0.3,
                             action_history=history)
    turn = 1.7
    c, s = np.cos(turn), np.sin(turn)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    turned = build_observation(goal + rz @ (position - goal), rz @ velocity,
                               quat_multiply(euler_to_quat(np.array([0.0, 0.0, turn])), quat), rates, np.zeros(4), goal,
                               layout=LAYOUT, goal_yaw_rad=0.3 + turn, action_history=history)
    np.testing.assert_allclose(turned, base, atol=1e-12)
    assert base.shape == (LAYOUT.dim(True),) == (18 + 12 + 4 + 12,)
    np.testing.assert_array_equal(base[18:30], history[:, :4].ravel())
    np.testing.assert_array_equal(base[34:46], history[:, 4:].ravel())


@pytest.mark.parametrize("tilts, history_len, delay_input", [(4, 3, False), (0, 2, False), (4, 0, False), (4, 1, True),
                                                             (0, 1, True)])
def test_the_autopilot_sees_the_observation_training_builds_for_a_batch(tilts, history_len, delay_input):
    """The autopilot's one-vehicle observation (built in floats) is the batched one, row for row."""
    rng = np.random.default_rng(11)
    layout = ObservationLayout(heading_frame=True, action_history=history_len, delay_input=delay_input)
    for _ in range(50):
        position, velocity, rates, goal = rng.normal(size=(4, 3))
        quat = euler_to_quat(rng.normal(size=3))
        tilt, yaw = rng.normal(size=tilts), rng.uniform(-4.0, 4.0)
        history = rng.uniform(-1, 1, (history_len, 4 + tilts))
        delay = float(rng.integers(0, 5))
        one = build_observation(position, velocity, quat, rates, tilt, goal, layout=layout, goal_yaw_rad=yaw,
                                action_history=history, delay_periods=delay)
        batch = build_observation(position[None], velocity[None], quat[None], rates[None], tilt[None], goal, layout=layout,
                                  goal_yaw_rad=np.array([yaw]), action_history=history[None], delay_periods=np.array([delay]))
        np.testing.assert_allclose(one, batch[0], rtol=0.0, atol=1e-14)
        if delay_input:
            assert one[layout.delay_index] == delay and layout.delay_index == 18 + 4 * history_len


def test_the_heading_error_is_what_the_vehicle_faces_minus_the_setpoint_heading():
    obs = build_observation(np.zeros(3), np.zeros(3), euler_to_quat(np.array([0.0, 0.0, 1.0])), np.zeros(3), np.zeros(0),
                            np.zeros(3), layout=LAYOUT, goal_yaw_rad=0.25, action_history=np.zeros((3, 4)))
    assert heading_error_rad(obs) == pytest.approx(0.75)


def test_an_action_reaches_the_rotors_only_after_the_episode_delay():
    b = batch(delay_steps_max=5)
    b.delay[:] = [0, 1, 3, 5]
    thrusts, observed = [], []
    for step in range(7):
        action = np.full((4, 4), 1.0 if step == 0 else 0.0)
        observed.append(b.step(action)[0].copy())
        thrusts.append(b.vehicles.ctrl[:, 0].copy())
    hover = b.params.hover_thrust_n
    top = hover + (b.params.thrust_max_n - b.params.thrust_min_n) / 2.0
    for env, delay in enumerate([0, 1, 3, 5]):
        column = [t[env] for t in thrusts]
        assert column[delay] == pytest.approx(top)
        assert all(v == pytest.approx(hover) for k, v in enumerate(column) if k != delay)
    np.testing.assert_array_equal(observed[2][:, 18:26], 0.0)    # the two latest actions
    np.testing.assert_array_equal(observed[2][:, 26:30], 1.0)    # three steps back: the full-thrust one


def test_a_training_push_is_level_and_acts_for_its_duration_from_a_step_of_the_episodes_first_half():
    task = HoverTask(max_steps=100)
    pushed, calm = (HoverBatch(load_vehicle("quadcopter"), task, 1, FaultConfig(), Randomisation(),
                               FlightConditions(action_history=1, gust_force_g=g, gust_duration_s=0.2)) for g in (0.6, 0.0))
    for b in (pushed, calm):
        b.seed(0, 7)
        b.reset_envs([0])
        b.vehicles.reset(0, position_m=task.goal_m)      # at rest on the goal, at hover thrust
    mass_g = pushed.params.mass_kg * 9.81
    push, start = pushed.gust_n[0].copy(), int(pushed.gust_from[0])
    assert 0.0 < np.linalg.norm(push) <= 0.6 * mass_g and push[2] == 0.0 and 0 <= start < 50
    applied = []
    for _ in range(start + 20):
        for b in (pushed, calm):
            b.step(np.zeros((1, 4)))
        applied.append(pushed.vehicles.push_n[0].copy())
    assert all(np.all(f == 0.0) for f in applied[:start])
    np.testing.assert_array_equal(applied[start:], np.tile(push, (20, 1)))
    gained = pushed.vehicles.velocity_mps[0] - calm.vehicles.velocity_mps[0]
    expected = push / pushed.params.mass_kg * 0.2     # F / m over the push's 0.2 s
    assert np.linalg.norm(gained[:2] - expected[:2]) < 0.2 * np.linalg.norm(expected)


def test_with_the_delay_input_each_episode_sees_the_delay_its_actions_fly_through():
    b = batch("tiltrotor", n=8, delay_steps_max=4, delay_input=True)
    layout = b.layout
    assert layout.delay_input and layout.base_dim == 18 + 3 * 4 + 1 and layout.dim(True) == layout.base_dim + 4 + 3 * 4
    assert len(set(b.delay.tolist())) > 1                      # drawn per episode
    obs = b.step(np.zeros((8, 8)))[0]
    np.testing.assert_array_equal(obs[:, layout.delay_index], b.delay)
    np.testing.assert_array_equal(b.true_obs[:, layout.delay_index], b.delay)   # the critic knows it too
    thrust, tilt = layout.history_slices(True)
    assert thrust.stop == layout.delay_index and tilt.start == layout.delay_index + 1 + 4


def test_a_delay_input_policy_file_says_so_and_trials_tell_it_the_delay_they_fly_through(tmp_path):
    from autopilot.control.policy import load_actor
    from learn.onnx_export import export_onnx
    from learn.trials import TrialConditions, run_trial

    layout = ObservationLayout(heading_frame=True, action_history=1, delay_input=True)
    path = export_policy(TiltActor(layout=layout), tmp_path / "policy.npz", ground=True)
    onnx_path, _error = export_onnx(path, tmp_path / "policy.onnx")
    params = load_vehicle("tiltrotor")
    for actor in (NumpyActor.load(path), load_actor(onnx_path)):
        assert actor.layout == layout
        controller = PolicyController(params, actor)
        run_trial(params, dataclasses.replace(HoverTask(), max_steps=3), controller, 0,
                  conditions=TrialConditions.flight(delay_ms=30.0))
        assert controller.last_observation[layout.delay_index] == 3.0
    paper_layout_with_delay = dict(np.load(path))
    paper_layout_with_delay["observation"] = np.array("paper")
    del paper_layout_with_delay["action_history"]
    np.savez(tmp_path / "bad.npz", **paper_layout_with_delay)
    with pytest.raises(PolicyError, match="the paper's layout has no delay input"):
        NumpyActor.load(tmp_path / "bad.npz")


def test_observation_noise_reaches_the_policy_but_reward_and_termination_see_the_truth():
    b = batch(position_noise_m=0.05, velocity_noise_mps=0.02, attitude_noise_rad=0.01, rate_noise_rads=0.01)
    obs, reward, terminated, _, info = b.step(np.zeros((4, 4)))
    assert np.all(np.abs(obs[:, :3] - b.true_obs[:, :3]) > 0)
    np.testing.assert_allclose(reward, sum(reward_terms(b.task, b.true_obs, np.zeros((4, 4)), b.layout).values()))
    np.testing.assert_allclose(info["distance_m"], np.linalg.norm(b.true_obs[:, :3], axis=1))


def test_takeoff_episodes_start_at_rest_on_the_ground_and_landing_episodes_aim_at_or_under_it():
    takeoff = batch(takeoff_fraction=1.0)
    rest = takeoff.rest_height_m
    assert 0.0 < rest < 0.2
    np.testing.assert_allclose(takeoff.vehicles.position_m[:, 2], rest)
    assert np.all(takeoff.goal[:, 2] >= rest + 0.3)
    np.testing.assert_array_equal(takeoff.vehicles.rotor_thrust_n, 0.0)
    for _ in range(20):   # idle rotors: it stays on the ground
        takeoff.step(np.full((4, 4), -1.0))
    assert np.all(np.abs(takeoff.vehicles.position_m[:, 2] - rest) < 0.01)
    landing = batch(landing_fraction=1.0)
    assert np.all(landing.goal[:, 2] <= rest + 0.05) and np.all(landing.goal[:, 2] >= rest - 0.5)
    assert np.all(landing.vehicles.position_m[:, 2] > rest)


def test_moving_goals_start_at_the_vehicle_and_lead_it_toward_their_end_as_the_navigators_carrot():
    b = batch(takeoff_fraction=0.5, landing_fraction=0.5, goal_speed_mps=1.5, n=16)
    assert (b.goal_step_m > 0).all()
    np.testing.assert_allclose(b.goal, b.vehicles.position_m)              # the carrot starts where the vehicle is
    landing = b.goal_end[:, 2] < b.vehicles.position_m[:, 2]
    assert landing.any() and (~landing).any()
    speeds = b.goal_step_m / b.dt_s
    assert np.all((speeds[~landing] >= 0.45 - 1e-9) & (speeds[~landing] <= 1.5 + 1e-9))   # climbing: 0.3-1 x 1.5 m/s
    assert np.all(speeds[landing] <= 0.7 + 1e-9)                                            # about MPC_LAND_SPEED
    ends, before = b.goal_end.copy(), b.goal.copy()
    b.step(np.zeros((16, 4)))
    assert np.all(np.einsum("ij,ij->i", b.goal - before, ends - before) > 0)                # toward its end
    for _ in range(200):   # motors idle: the vehicles fall or sit, and the carrot never leads them by more than the lead
        b.step(np.full((16, 4), -1.0))
        assert np.all(np.linalg.norm(b.goal - b.vehicles.position_m, axis=1) <= b.goal_lead_m + 1e-9)
    fixed = batch(takeoff_fraction=1.0)
    assert not (fixed.goal_step_m > 0).any() and np.all(fixed.goal[:, 2] >= fixed.rest_height_m + 0.3)   # 0: goals stand


def test_leg_episodes_start_near_level_and_carry_the_goal_along_a_mostly_level_leg_at_the_cruise_speed():
    b = batch("tiltrotor", leg_fraction=1.0, n=16)
    np.testing.assert_allclose(b.goal, b.vehicles.position_m)              # the carrot starts where the vehicle is
    leg = b.goal_end - b.vehicles.position_m
    assert np.all((np.linalg.norm(leg, axis=1) >= 1.5 - 1e-9) & (np.linalg.norm(leg, axis=1) <= 4.0 + 1e-9))
    assert np.all(np.abs(leg[:, 2]) <= 0.5 + 1e-9)
    speeds = b.goal_step_m / b.dt_s
    cruise = NavigatorSettings().cruise_speed_mps
    assert np.all((speeds >= 0.5 * cruise - 1e-9) & (speeds <= cruise + 1e-9))
    assert all(tilt_cosine(q) > np.cos(0.3) for q in b.vehicles.quaternion_wxyz)   # near level, whatever the heading
    before = b.goal.copy()
    b.step(np.zeros((16, b.params.n_actuators)))
    np.testing.assert_allclose(np.einsum("ij,ij->i", b.goal - before, leg / np.linalg.norm(leg, axis=1)[:, None]),
                               b.goal_step_m, atol=0.01 * b.goal_step_m.min())   # a step along its leg
    for _ in range(100):   # wherever the vehicle goes, the goal stays within the carrot's lead of it
        b.step(np.zeros((16, b.params.n_actuators)))
        assert np.all(np.linalg.norm(b.goal - b.vehicles.position_m, axis=1) <= b.goal_lead_m + 1e-9)
    assert not (batch("tiltrotor", n=16).goal_step_m > 0).any()              # 0: no legs, every goal stands


def test_the_flight_recipe_trains_the_flight_layout_with_every_condition_on():
    cfg = load_config("flight")
    assert cfg.layout.heading_frame and cfg.layout.action_history == cfg.flight.action_history > 0
    assert cfg.flight.ground and cfg.flight.delay_steps_max > 0 and cfg.alpha_yaw > 0
    assert not load_config("fast").layout.heading_frame


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_a_shipped_flight_policy_names_the_bundled_recipe_that_trains_it(vehicle):
    manifest = json.loads((POLICY_DIR / "flight" / "manifest.json").read_text())
    shipped = manifest["policies"][vehicle]
    # settings added since the policy shipped are absent from its manifest, at their defaults
    assert load_config(shipped["config"]) == from_mapping(PPOConfig, shipped["settings"], "manifest.json")
    assert f"--config {shipped['config']} --seed {shipped['seed']}" in shipped["made_by"]


def test_a_recipe_with_a_base_changes_only_the_keys_it_writes(tmp_path):
    tilt, flight = load_config("flight_tiltrotor"), load_config("flight")
    assert (tilt.total_steps, tilt.update_epochs, tilt.minibatch_size, tilt.final_sigma, tilt.alpha_p_axes) == \
        (5_000_000, 5, 2048, 0.1, 0.5)
    assert (tilt.flight.delay_steps_max, tilt.flight.delay_input) == (3, True)
    assert dataclasses.replace(tilt, total_steps=flight.total_steps, update_epochs=flight.update_epochs,
                               minibatch_size=flight.minibatch_size, final_sigma=flight.final_sigma, alpha_p_axes=0.0,
                               flight=dataclasses.replace(tilt.flight, delay_steps_max=4, delay_input=False)) == flight
    long = load_config("flight_tiltrotor_long")   # the shipped tilt-rotor's: a base's base
    assert long == dataclasses.replace(tilt, total_steps=9_000_000, update_epochs=10, minibatch_size=4096)
    (tmp_path / "shorter.yaml").write_text("base: flight_tiltrotor\ntotal_steps: 1000\n")
    assert load_config(str(tmp_path / "shorter.yaml")) == dataclasses.replace(tilt, total_steps=1000)
    (tmp_path / "faster_link.yaml").write_text("base: flight_tiltrotor\nflight:\n  delay_steps_max: 2\n")
    assert load_config(str(tmp_path / "faster_link.yaml")) == dataclasses.replace(
        tilt, flight=dataclasses.replace(tilt.flight, delay_steps_max=2))   # the section's other keys stay
    (tmp_path / "unknown.yaml").write_text("base: no_such_recipe\n")
    with pytest.raises(ConfigError, match="base: no recipe 'no_such_recipe'"):
        load_config(str(tmp_path / "unknown.yaml"))
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(ConfigError, match="leads back"):
        load_config(str(tmp_path / "a.yaml"))


@pytest.mark.parametrize("actor_cls", [QuadActor, TiltActor])
def test_a_policy_file_carries_its_layout_and_ground_training_into_the_autopilot(tmp_path, actor_cls):
    params = load_vehicle("quadcopter" if actor_cls is QuadActor else "tiltrotor")
    actor = actor_cls(layout=LAYOUT)
    loaded = NumpyActor.load(export_policy(actor, tmp_path / "policy.npz", ground=True))
    assert loaded.layout == LAYOUT and loaded.ground and loaded.obs_dim == LAYOUT.dim(params.has_tilt)
    controller = PolicyController(params, loaded)
    state = VehicleState(0.0, np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3),
                         tilt_rad=np.zeros(4) if params.has_tilt else np.zeros(0))
    setpoint = Setpoint(position_m=np.array([0.2, 0.0, 1.0]), yaw_rad=0.5)
    first = controller.update(state, setpoint, 0.01)
    controller.update(state, setpoint, 0.01)
    np.testing.assert_allclose(controller.last_observation[18:22], np.clip(controller.history[1, :4], -1, 1))
    assert np.all(np.isfinite(first.thrust_n))
    controller.reset()
    assert not controller.history.any()
    paper = NumpyActor.load(export_policy(actor_cls(), tmp_path / "paper.npz"))
    assert paper.layout.name == "paper" and not paper.ground


@pytest.mark.parametrize("key, value, reason", [("observation", "pixels", "unknown observation layout 'pixels'"),
                                                ("thrust_range", "ludicrous", "unknown thrust range 'ludicrous' \\(known: paper, full\\)")])
def test_a_policy_file_naming_an_unknown_observation_or_thrust_range_is_refused_with_the_reason(tmp_path, key, value, reason):
    path = export_policy(QuadActor(layout=LAYOUT), tmp_path / "policy.npz")
    arrays = dict(np.load(path))
    arrays[key] = np.array(value)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(PolicyError, match=reason):
        NumpyActor.load(tmp_path / "bad.npz")


def test_a_ground_trained_policy_flies_down_to_the_ground_and_a_paper_policy_hands_it_to_the_pid(tmp_path):
    params = load_vehicle("quadcopter")
    low = VehicleState(0.0, np.array([0.0, 0.0, 0.1]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    setpoint = Setpoint(position_m=np.array([0.0, 0.0, -0.3]))
    for ground, expected in ((True, POLICY), (False, PID)):
        actor = NumpyActor.load(export_policy(QuadActor(layout=LAYOUT), tmp_path / f"{ground}.npz", ground=ground))
        sup = Supervisor(PolicyController(params, actor), CascadedPID(params), Envelope(handback_s=0.0))
        decisions = [sup.update(low, setpoint, 0.01, 0.0) for _ in range(3)]
        assert decisions[-1].controller == expected


def test_a_flight_layout_tilt_rotor_policy_runs_the_same_in_onnxruntime(tmp_path):
    from autopilot.control.policy import load_actor
    from learn.onnx_export import export_onnx

    path = export_policy(TiltActor(layout=LAYOUT), tmp_path / "policy.npz", ground=True)
    onnx_path, _error = export_onnx(path, tmp_path / "policy.onnx")
    numpy_actor, onnx_actor = NumpyActor.load(path), load_actor(onnx_path)
    assert onnx_actor.layout == LAYOUT and onnx_actor.ground
    obs = np.random.default_rng(5).normal(size=(50, numpy_actor.obs_dim))
    np.testing.assert_allclose([onnx_actor(o) for o in obs], [numpy_actor(o) for o in obs], atol=1e-5)
    PolicyController(load_vehicle("tiltrotor"), onnx_actor)


class _Kick:
    """Full thrust on its first call, hover after; remembers the states it was shown."""

    def __init__(self, params):
        self.params, self.seen = params, []

    def reset(self):
        self.seen.clear()

    def update(self, state, setpoint, dt):
        from vectorpilot.messages import ActuatorCommand

        self.seen.append(state.position_m.copy())
        thrust = self.params.thrust_max_n if len(self.seen) == 1 else self.params.hover_thrust_n
        return ActuatorCommand(thrust_n=np.full(4, thrust), tilt_rate_rads=np.zeros(self.params.n_actuators - 4))


def test_a_trial_through_the_flight_conditions_delays_the_commands_and_shows_a_noisy_state():
    from learn.trials import TrialConditions, run_trial

    params = load_vehicle("quadcopter")
    conditions = TrialConditions.flight(delay_ms=30.0)
    assert conditions.delay_steps == 3 and conditions.sensing.position_noise_m > 0
    kick = _Kick(params)
    result = run_trial(params, dataclasses.replace(HoverTask(), max_steps=10), kick, 3, record=True, conditions=conditions)
    applied = result.trajectory["thrust_n"][:, 0]
    assert applied[3] == pytest.approx(params.thrust_max_n)
    assert np.allclose(np.delete(applied, 3), params.hover_thrust_n)
    errors = np.linalg.norm(np.array(kick.seen) - result.trajectory["position_m"], axis=1)
    assert np.all(errors > 1e-4) and np.all(errors < 0.5)


def test_a_ground_trained_policy_lifts_off_from_the_first_armed_tick(tmp_path):
    params = load_vehicle("quadcopter")
    resting = VehicleState(0.0, np.array([0.0, 0.0, 0.04]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    climb = Setpoint(position_m=np.array([0.0, 0.0, 0.3]))
    actor = NumpyActor.load(export_policy(QuadActor(layout=LAYOUT), tmp_path / "ground.npz", ground=True))
    sup = Supervisor(PolicyController(params, actor), CascadedPID(params), Envelope(handback_s=1.0))
    assert sup.update(resting, climb, 0.01, 0.0).controller == POLICY


def test_the_setpoint_trim_moves_the_setpoint_against_a_steady_offset_and_only_near_it():
    from autopilot.control.trim import SetpointTrim, TrimSettings

    trim = SetpointTrim(TrimSettings(gain_per_s=0.5, limit_m=0.2, zone_m=0.3))
    setpoint = Setpoint(position_m=np.array([1.0, 2.0, 3.0]), yaw_rad=np.pi / 2)
    high = VehicleState(0.0, np.array([1.0, 2.1, 3.1]), np.zeros(3), euler_to_quat(np.array([0.0, 0.0, np.pi / 2])), np.zeros(3))
    for _ in range(100):  # 1 s sitting 10 cm high and 10 cm north (the heading frame's -x at yaw 90 deg)
        shown = trim.update(high, setpoint, 0.01)
    np.testing.assert_allclose(shown.position_m, [1.0, 2.0 - 0.05, 3.0 - 0.05], atol=1e-9)
    for _ in range(1000):
        shown = trim.update(high, setpoint, 0.01)
    np.testing.assert_allclose(shown.position_m, [1.0, 1.8, 2.8], atol=1e-9)   # clipped at the limit
    far = dataclasses.replace(high, position_m=np.array([1.0, 2.0, 3.5]))
    assert trim.update(far, setpoint, 0.01).position_m == pytest.approx(shown.position_m)
    trim.reset()
    np.testing.assert_array_equal(trim.update(far, setpoint, 0.01).position_m, setpoint.position_m)


def test_a_tilted_policy_is_shown_its_own_heading_until_it_comes_level():
    from autopilot.control.trim import SetpointTrim, TrimSettings

    setpoint = Setpoint(position_m=np.zeros(3), yaw_rad=0.9)
    trim = SetpointTrim(TrimSettings(yaw_level_power=4.0))
    shown = {roll: trim.update(VehicleState(0.0, np.zeros(3), np.zeros(3), euler_to_quat(np.array([roll, 0.0, 0.1])),
                                            np.zeros(3)), setpoint, 0.01).yaw_rad
             for roll in (0.0, math.pi / 3, 2.0)}
    assert shown[0.0] == pytest.approx(0.9)                       # level: the setpoint's heading
    assert shown[math.pi / 3] == pytest.approx(0.1 + 0.8 / 16)    # 60 deg off level: 1/16 of the error
    assert shown[2.0] == pytest.approx(0.1)                       # past its side: its own heading
    every_tilt = SetpointTrim(TrimSettings(yaw_level_power=0.0))
    tilted = VehicleState(0.0, np.zeros(3), np.zeros(3), euler_to_quat(np.array([1.0, 0.0, 0.1])), np.zeros(3))
    assert every_tilt.update(tilted, setpoint, 0.01).yaw_rad == 0.9


def test_the_trim_belongs_to_flight_task_policies_and_its_gain_is_a_ground_parameter(tmp_path):
    from autopilot.flight_core import FlightCore
    from autopilot.parameters import flight_parameters

    paper = PolicyController(load_vehicle("quadcopter"), NumpyActor.load(export_policy(QuadActor(), tmp_path / "p.npz")))
    assert paper.trim is None
    flight_path = export_policy(QuadActor(layout=LAYOUT), tmp_path / "f.npz", ground=True)
    core = FlightCore(load_vehicle("quadcopter"), policy_path=str(flight_path))
    table = flight_parameters(core)
    table.set("POL_TRIM_GAIN", 0.25)
    table.set("POL_YAW_LEVEL", 2.0)
    assert core.policy.trim.settings.gain_per_s == 0.25 and core.policy.trim.settings.yaw_level_power == 2.0
    assert len(flight_parameters(FlightCore(load_vehicle("quadcopter"), controller="pid"))) == len(table)


def test_episodes_start_again_from_where_recent_ones_left_the_cube():
    conditions = FlightConditions(failed_start_replay=1.0, position_noise_m=0.01)
    b = HoverBatch(load_vehicle("tiltrotor"), HoverTask(so3_episodes=0), 8, FaultConfig(), Randomisation(), conditions)
    for i in range(8):
        b.seed(i, 300 + i)
    b.reset_envs(range(8))
    first = [dict(s) for s in b.starts]
    failed = np.zeros(8, dtype=bool)
    for _ in range(400):
        terminated = b.step(np.tile([1.0, -1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0], (8, 1)))[2]   # tumbles out
        failed |= terminated
        if terminated.all() or failed.all():
            break
    assert failed.all()
    lost = {tuple(s["position_m"]) for s in b.failed_starts}
    assert lost == {tuple(s["position_m"]) for s in first}
    b.reset_envs(range(8))
    np.testing.assert_array_equal(b.vehicles.velocity_mps, np.array([s["velocity_mps"] for s in b.starts]))
    assert {tuple(p) for p in b.vehicles.position_m} <= lost          # every airborne episode replays one (share 1.0)
    plain = HoverBatch(load_vehicle("tiltrotor"), HoverTask(so3_episodes=0), 8, FaultConfig(), Randomisation(),
                       dataclasses.replace(conditions, failed_start_replay=0.0))
    assert not plain._replay and not plain.failed_starts


def test_a_recipe_weighs_roll_pitch_and_the_servo_tilts_in_the_training_reward_as_it_says(tmp_path):
    recipe = tmp_path / "upright.yaml"
    recipe.write_text("base: flight_tiltrotor\nalpha_attitude: 0.5\nalpha_servo_tilt: 0.2\n")
    layout = ObservationLayout(heading_frame=True, action_history=1)
    tilts = np.array([0.3, 0.0, -0.4, 0.0])
    obs = build_observation(np.zeros(3), np.zeros(3), euler_to_quat(np.array([0.3, -0.2, 0.0])), np.zeros(3), tilts,
                            np.zeros(3), layout=layout, goal_yaw_rad=0.0, action_history=np.zeros((1, 8)))
    for name, attitude, servos in (("flight_tiltrotor", 0.1, 0.5), (str(recipe), 0.5, 0.2)):
        terms = reward_terms(training_task(load_config(name)), obs, np.zeros(8), layout)
        assert terms["roll"] == pytest.approx(-attitude * 0.3) and terms["pitch"] == pytest.approx(-attitude * 0.2)
        assert terms["tilt"] == pytest.approx(-servos * 0.5)


def test_a_recipe_charges_the_position_error_per_axis_when_it_says(tmp_path):
    recipe = tmp_path / "axes.yaml"
    recipe.write_text("base: flight\nalpha_p_axes: 0.25\n")
    layout = ObservationLayout(heading_frame=True, action_history=1)
    obs = build_observation(np.array([0.6, 0.0, 0.3]), np.zeros(3), euler_to_quat(np.zeros(3)), np.zeros(3), np.zeros(4),
                            np.zeros(3), layout=layout, goal_yaw_rad=0.0, action_history=np.zeros((1, 8)))
    assert "position_axes" not in reward_terms(training_task(load_config("flight")), obs, np.zeros(8), layout)
    terms = reward_terms(training_task(load_config(str(recipe))), obs, np.zeros(8), layout)
    assert terms["position_axes"] == pytest.approx(-0.25 * 0.9)
    bundled = reward_terms(training_task(load_config("flight_tiltrotor")), obs, np.zeros(8), layout)
    assert bundled["position_axes"] == pytest.approx(-0.5 * 0.9)


def test_a_recipe_can_let_a_tilted_body_right_itself_before_its_heading_counts(tmp_path):
    recipe = tmp_path / "level_first.yaml"
    recipe.write_text("base: flight_tiltrotor\nheading_level_power: 4\n")
    layout = ObservationLayout(heading_frame=True, action_history=1)
    obs = np.stack([build_observation(np.zeros(3), np.zeros(3), euler_to_quat(np.array([roll, 0.0, 0.5])), np.zeros(3),
                                      np.zeros(4), np.zeros(3), layout=layout, goal_yaw_rad=0.0,
                                      action_history=np.zeros((1, 8)))
                    for roll in (0.0, math.pi / 3, 2.5)])
    error = np.abs(heading_error_rad(obs))
    assert error == pytest.approx([0.5, 0.5, 0.5], abs=0.3)
    plain = reward_terms(training_task(load_config("flight_tiltrotor")), obs, np.zeros((3, 8)), layout)["heading"]
    np.testing.assert_allclose(plain, -0.5 * error)
    level_first = reward_terms(training_task(load_config(str(recipe))), obs, np.zeros((3, 8)), layout)["heading"]
    np.testing.assert_allclose(level_first, -0.5 * error * [1.0, 0.5 ** 4, 0.0], atol=1e-12)
