"""The learning environments follow Sec. 3 of the paper, and the vectorised one equals N single ones."""

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from learn.envs import HoverEnv, HoverVecEnv
from learn.registration import ENV_IDS
from learn.task import HoverTask
from vectorpilot.action import ActionError, scale_action
from vectorpilot.observation import E_OMEGA, E_P, E_TILT, E_V, ROTATION, build_observation
from vectorpilot.rotations import matrix_to_euler, quat_to_matrix
from vectorpilot.vehicle import GRAVITY_MPS2


@pytest.mark.parametrize("env_id", sorted(ENV_IDS.values()))
def test_registered_envs_pass_gymnasium_checks(env_id):
    env = gymnasium.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == ((22,) if "Tilt" in env_id else (18,))
    assert env.action_space.shape == ((8,) if "Tilt" in env_id else (4,))


def test_observation_holds_errors_rotation_rates_and_tilts(params):
    env = HoverEnv(params)
    obs, _ = env.reset(seed=3)
    v = env.vehicles
    np.testing.assert_allclose(obs[E_P], v.position_m[0] - np.array([0.0, 0.0, 5.0]))
    np.testing.assert_allclose(obs[E_V], v.velocity_mps[0])
    np.testing.assert_allclose(obs[ROTATION].reshape(3, 3), quat_to_matrix(v.quaternion_wxyz[0]), atol=1e-12)
    np.testing.assert_allclose(obs[E_OMEGA], v.angular_velocity_rads[0])
    if params.has_tilt:
        np.testing.assert_allclose(obs[E_TILT], v.tilt_rad[0])


def test_action_scaling_follows_equations_5_and_6(params):
    hover = params.mass_kg * GRAVITY_MPS2 / 4
    action = np.array([-1.0, 0.0, 0.5, 1.0] + ([1.0, -0.5, 0.0, 2.0] if params.has_tilt else []))
    thrust, rate = scale_action(action, params)
    np.testing.assert_allclose(thrust, [0.0, hover, hover + 3.75, hover + 7.5])  # F_h - 7.5 clips at F_min = 0
    if params.has_tilt:
        np.testing.assert_allclose(rate, np.array([1.0, -0.5, 0.0, 1.0]) * params.tilt_rate_max_rads)


def test_reward_parts_follow_equation_3_and_4(params):
    env = HoverEnv(params)
    env.reset(seed=5)
    action = np.full(params.n_actuators, 0.2)
    obs, reward, _, _, info = env.step(action)
    roll, pitch, _ = matrix_to_euler(obs[ROTATION].reshape(3, 3))
    expected = (5.0 - 0.25 * np.linalg.norm(action) - 1.0 * np.linalg.norm(obs[E_P]) - 0.05 * np.linalg.norm(obs[E_V])
                - 0.25 * np.linalg.norm(obs[E_OMEGA]) - 0.1 * abs(roll) - 0.1 * abs(pitch))
    if params.has_tilt:
        expected -= 0.5 * np.linalg.norm(obs[E_TILT])
    assert reward == pytest.approx(expected)
    parts = {k: v for k, v in info.items() if k.startswith("reward_")}
    assert sum(parts.values()) == pytest.approx(reward)
    assert ("reward_tilt" in parts) == params.has_tilt


def test_initial_states_follow_the_papers_distribution(params):
    env = HoverEnv(params, task=HoverTask(so3_episodes=100))
    rolls, pitches = [], []
    for episode in range(300):
        obs, info = env.reset(seed=episode if episode == 0 else None)
        assert info["episode_index"] == episode
        assert np.all(np.abs(obs[E_P]) <= 1.0)
        assert np.linalg.norm(obs[E_V]) <= 1.0 + 1e-9
        assert np.linalg.norm(obs[E_OMEGA]) <= 1.0 + 1e-9
        if params.has_tilt:
            assert np.all(np.abs(obs[E_TILT]) <= math.pi / 3)
        euler = matrix_to_euler(obs[ROTATION].reshape(3, 3))
        (rolls if episode < 100 else pitches).append(np.abs(euler[:2]).max())
    assert max(rolls) > math.pi / 2  # SO(3): some starts are upside down
    assert max(pitches) <= math.pi / 3 + 1e-9  # afterwards roll, pitch, yaw within +-pi/3


def test_episode_terminates_outside_the_bound_cube(params):
    env = HoverEnv(params)
    env.reset(seed=0)
    for _ in range(400):
        obs, _, terminated, truncated, _ = env.step(np.full(params.n_actuators, -1.0))  # motors off: it falls
        if terminated:
            break
    assert terminated and not truncated
    assert np.abs(obs[E_P]).max() > 1.5


def test_episode_is_truncated_after_max_steps(params):
    env = HoverEnv(params, task=HoverTask(max_steps=20, start_speed_max_mps=0, start_rate_max_rads=0,
                                          start_attitude_max_rad=0, start_tilt_max_rad=0, so3_episodes=0))
    env.reset(seed=0)
    hover = np.zeros(params.n_actuators)
    for step in range(20):
        _, _, terminated, truncated, _ = env.step(hover)
        assert not terminated
        assert truncated == (step == 19)


def test_same_seed_gives_the_same_episode(params):
    def rollout():
        env = HoverEnv(params)
        obs, _ = env.reset(seed=42)
        rng = np.random.default_rng(1)
        out = [obs]
        for _ in range(50):
            obs, *_ = env.step(rng.uniform(-1, 1, params.n_actuators))
            out.append(obs)
        return np.array(out)
    np.testing.assert_array_equal(rollout(), rollout())


def test_control_period_is_a_parameter(params):
    env = HoverEnv(params, task=HoverTask(control_substeps=5))
    env.reset(seed=0)
    env.step(np.zeros(params.n_actuators))
    assert env.dt == pytest.approx(0.05)
    assert env.vehicles.time_s[0] == pytest.approx(0.05)


def test_vector_env_equals_single_envs_with_the_same_seeds(params):
    n, steps = 4, 300
    task = HoverTask(so3_episodes=3)
    vec = HoverVecEnv(n, params, task=task)
    singles = [HoverEnv(params, task=task) for _ in range(n)]
    vec_obs, _ = vec.reset(seed=10)
    single_obs = np.array([env.reset(seed=10 + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_array_equal(vec_obs, single_obs)
    rng = np.random.default_rng(0)
    episodes_ended = 0
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (n, params.n_actuators))
        obs, reward, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(actions[i])
            assert (te, tr) == (terminated[i], truncated[i])
            assert r == reward[i]
            if te or tr:
                episodes_ended += 1
                np.testing.assert_array_equal(info["final_obs"][i], o)
                o, _ = env.reset()
            np.testing.assert_array_equal(obs[i], o)
    assert episodes_ended > n  # the comparison crossed autoresets, and the SO(3) -> +-pi/3 switch


@pytest.mark.parametrize("bad, message", [
    (np.full(3, 0.0), "must have"),
    (np.array([np.nan] * 8), "non-finite"),
    (np.array([np.inf] * 8), "non-finite"),
])
def test_bad_actions_are_rejected_with_a_clear_error(bad, message):
    env = HoverEnv("tiltrotor")
    env.reset(seed=0)
    with pytest.raises(ActionError, match=message):
        env.step(bad)
    vec = HoverVecEnv(2, "tiltrotor")
    vec.reset(seed=0)
    with pytest.raises(ActionError):
        vec.step(np.stack([bad, bad]) if bad.shape == (8,) else np.zeros((2, 3)))
    env.step(np.zeros(8))  # and the environment keeps working


def test_one_observation_builder_serves_batches_and_single_states():
    rng = np.random.default_rng(0)
    pos, vel, omega, tilt = rng.normal(size=(4, 5, 3))[0], rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), rng.normal(size=(5, 4))
    quat = rng.normal(size=(5, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    goal = np.array([0.0, 0.0, 5.0])
    batch = build_observation(pos, vel, quat, omega, tilt, goal)
    for i in range(5):
        np.testing.assert_array_equal(batch[i], build_observation(pos[i], vel[i], quat[i], omega[i], tilt[i], goal))


def test_goal_bonus_is_off_by_default_and_paid_only_near_the_goal():
    from learn.task import reward_terms

    obs = np.zeros((2, 18))
    obs[:, ROTATION] = np.eye(3).flatten()
    obs[1, 0] = 0.5  # half a metre off
    assert "goal_bonus" not in reward_terms(HoverTask(), obs, np.zeros((2, 4)))
    terms = reward_terms(HoverTask(goal_bonus=15.0), obs, np.zeros((2, 4)))
    np.testing.assert_array_equal(terms["goal_bonus"], [15.0, 0.0])


def test_reward_parts_are_the_same_given_the_distance_the_environment_has_already():
    from learn.task import distance_to_goal, reward_terms

    rng = np.random.default_rng(2)
    obs = rng.uniform(-1, 1, (6, 22))
    obs[:, ROTATION] = quat_to_matrix(rng.normal(size=(6, 4)) / 2.0).reshape(6, 9)
    task = HoverTask(goal_bonus=15.0, goal_bonus_radius_m=1.0, precision_bonus=2.0)
    action = rng.uniform(-1, 1, (6, 8))
    computed = reward_terms(task, obs, action)
    given = reward_terms(task, obs, action, distance_m=distance_to_goal(obs))
    assert computed.keys() == given.keys()
    for part in computed:
        np.testing.assert_array_equal(computed[part], given[part], err_msg=part)


def test_per_axis_position_term_charges_a_miss_across_a_larger_error_to_first_order():
    from learn.task import reward_terms

    obs = np.zeros((2, 18))
    obs[:, ROTATION] = np.eye(3).flatten()
    obs[:, 0] = 0.6          # 0.6 m behind the goal
    obs[1, 2] = 0.3          # and 0.3 m above it
    default = reward_terms(HoverTask(), obs, np.zeros((2, 4)))
    assert "position_axes" not in default
    plain = default["position"]
    axes = reward_terms(HoverTask(alpha_p_axes=0.5), obs, np.zeros((2, 4)))["position_axes"]
    assert plain[0] - plain[1] == pytest.approx(math.hypot(0.6, 0.3) - 0.6)     # 0.07: second order
    np.testing.assert_allclose(axes, [-0.3, -0.45])                               # 0.15: first order
