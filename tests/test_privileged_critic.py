"""The privileged critic (`PPOConfig.privileged_critic`): in training the critic values the
true state together with what the policy cannot observe (the actions still on their way to
the rotors, the episode's delay, the disturbance, the drawn dynamics); the policy, and the
file the autopilot flies, stay as they were."""

import dataclasses

import numpy as np
import pytest

from learn.envs import HoverBatch, HoverVecEnv, privileged_dim
from learn.export import export_policy
from learn.ppo import Agent, load_config, train, training_task
from learn.task import FlightConditions, HoverTask
from sitl.faults import FaultConfig, Randomisation
from vectorpilot.config import ConfigError
from vectorpilot.vehicle import load_vehicle

TINY = dict(total_steps=4 * 32 * 4, num_envs=4, num_steps=32, minibatch_size=64, update_epochs=2, checkpoint_every=2,
            train_max_steps=20, privileged_critic=True)


def test_the_critic_sees_the_actions_still_on_their_way_to_the_rotors_and_the_delay():
    conditions = FlightConditions(delay_steps_max=3, position_noise_m=0.1, disturbance_force_g=0.05, dynamics_spread=0.1)
    b = HoverBatch(load_vehicle("quadcopter"), HoverTask(), 4, FaultConfig(), Randomisation(), conditions)
    for i in range(4):
        b.seed(i, 40 + i)
    b.reset_envs(range(4))
    b.delay[:] = [0, 1, 2, 3]
    actions = [np.full((4, 4), value) for value in (0.1, 0.2, 0.3)]
    for action in actions:
        b.step(action)
    extra = b.privileged()
    assert extra.shape == (4, privileged_dim(conditions, 4))
    pending = extra[:, :12].reshape(4, 3, 4)
    for env, delay in enumerate([0, 1, 2, 3]):
        expected = [0.3, 0.2, 0.1][:delay] + [0.0] * (3 - delay)     # the latest first, none past the delay
        np.testing.assert_array_equal(pending[env, :, 0], expected)
        np.testing.assert_array_equal(extra[env, 12:16], np.eye(4)[delay])
    np.testing.assert_allclose(extra[:, 16:19], b.vehicles.push_n / (0.05 * b.params.mass_kg * 9.81))
    assert np.abs(extra[:, 19:23]).max() <= 1.0 and np.abs(extra[:, 19:23]).max() > 0.0   # the drawn dynamics, in units of the spread
    critic = b.critic_observation()
    np.testing.assert_array_equal(critic[:, :b.true_obs.shape[1]], b.true_obs)    # the truth, not the noisy observation
    assert not np.array_equal(b.obs, b.true_obs)


def test_a_finished_episode_is_valued_on_its_last_privileged_observation():
    cfg = dataclasses.replace(load_config("flight"), train_max_steps=5)
    env = HoverVecEnv(4, "quadcopter", task=training_task(cfg), conditions=cfg.flight)
    env.privileged_critic = True
    env.reset(seed=2)
    env.core.delay[:] = [1, 2, 3, 4]
    width = env.core.true_obs.shape[1]
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(np.full((4, 4), 0.5))
    assert truncated.all()
    final = info["final_critic_obs"][:, width:width + 16].reshape(4, 4, 4)
    for row, delay in enumerate([1, 2, 3, 4]):
        np.testing.assert_array_equal(final[row, :delay], 0.5)       # the ended episode's actions still on their way
    np.testing.assert_array_equal(env.critic_observation()[:, width:width + 16], 0.0)   # the new episode has none


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_a_privileged_critic_run_resumes_exactly_and_its_policy_file_is_an_ordinary_one(vehicle, tmp_path):
    cfg = dataclasses.replace(load_config("flight"), **TINY)
    params = load_vehicle(vehicle)
    saved = []
    whole = train(params, cfg, seed=6, on_checkpoint=saved.append)
    agent = whole.agent
    assert agent.critic.obs_dim == cfg.layout.dim(params.has_tilt) + privileged_dim(cfg.flight, params.n_actuators)
    assert agent.actor.obs_dim == cfg.layout.dim(params.has_tilt)
    resumed = train(params, cfg, seed=6, resume=saved[0])
    for (name, a), b in zip(agent.state_dict().items(), resumed.agent.state_dict().values()):
        assert np.array_equal(a.numpy(), b.numpy()), name
    plain = Agent(params.has_tilt, dataclasses.replace(cfg, privileged_critic=False))
    export_policy(agent.actor, tmp_path / "privileged.npz", ground=True)
    export_policy(plain.actor, tmp_path / "plain.npz", ground=True)
    a, b = np.load(tmp_path / "privileged.npz"), np.load(tmp_path / "plain.npz")
    assert sorted(a.files) == sorted(b.files)
    assert all(a[name].shape == b[name].shape for name in a.files)


def test_a_privileged_critic_without_flight_conditions_is_refused_with_the_reason(tmp_path):
    recipe = tmp_path / "bad.yaml"
    recipe.write_text("base: fast\nprivileged_critic: true\n")
    with pytest.raises(ConfigError, match="privileged_critic needs flight conditions"):
        load_config(str(recipe))
    recipe.write_text("base: flight\nprivileged_critic: true\nnormalize_obs: true\n")
    with pytest.raises(ConfigError, match="normalize_obs"):
        load_config(str(recipe))
