"""The full thrust range: a recipe's `full_thrust` lets actions span each rotor's 0-15 N (the
paper's scaling stops at 11.2 N), training flies it, and the policy file carries it into the
autopilot and its trials, in numpy and in onnxruntime."""

import dataclasses

import numpy as np
import pytest
import torch

from autopilot.control.policy import NumpyActor, PolicyController, load_actor
from learn.envs import HoverBatch
from learn.export import export_policy
from learn.networks import TiltActor
from learn.ppo import load_config
from learn.task import FlightConditions, HoverTask
from sitl.faults import FaultConfig, Randomisation
from vectorpilot.action import clip_one_action, scale_action, scale_one_action
from vectorpilot.messages import Setpoint, VehicleState
from vectorpilot.observation import ObservationLayout
from vectorpilot.vehicle import load_vehicle

LAYOUT = ObservationLayout(heading_frame=True, action_history=1)


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
def test_the_full_thrust_range_reaches_every_rotor_thrust_and_keeps_hover_at_zero_action(vehicle):
    params = load_vehicle(vehicle)
    actions = np.zeros((5, params.n_actuators))
    actions[:, :4] = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])[:, None]
    full, _ = scale_action(actions, params, "full")
    paper, _ = scale_action(actions, params)
    hover, low, top = params.hover_thrust_n, params.thrust_min_n, params.thrust_max_n
    np.testing.assert_allclose(full[:, 0], [low, (low + hover) / 2, hover, (hover + top) / 2, top])
    assert paper[2, 0] == pytest.approx(hover)
    assert paper[4, 0] == pytest.approx(hover + (top - low) / 2) and paper[4, 0] < top
    np.testing.assert_array_equal(scale_action(actions * 3.0, params, "full")[0], full[[0, 0, 2, 4, 4]])   # clipped first


@pytest.mark.parametrize("vehicle", ["quadcopter", "tiltrotor"])
@pytest.mark.parametrize("thrust_range", ["paper", "full"])
def test_one_action_scales_to_the_same_doubles_as_the_batch(vehicle, thrust_range):
    """The autopilot's per-tick scaling in floats gives the batched numpy scaling's bits,
    clipping, -0.0 and non-finite actions included."""
    params = load_vehicle(vehicle)
    rng = np.random.default_rng(7)
    edges = np.array([-np.inf, -3.0, -1.0, -0.5, -0.0, 0.0, 1e-17, 0.5, 1.0, 3.0, np.inf, np.nan])
    actions = np.concatenate([rng.uniform(-1.5, 1.5, (200, params.n_actuators)),
                              rng.choice(edges, (60, params.n_actuators))])
    for action in actions:
        clipped = clip_one_action(action)
        np.testing.assert_array_equal(clipped, np.clip(action, -1.0, 1.0))
        thrust, rate = scale_one_action(clipped, params, thrust_range)
        batch_thrust, batch_rate = scale_action(action, params, thrust_range)
        assert thrust.dtype == batch_thrust.dtype and rate.shape == batch_rate.shape
        assert thrust.tobytes() == batch_thrust.tobytes() and rate.tobytes() == batch_rate.tobytes()


def test_a_full_thrust_recipe_flies_its_episodes_on_the_whole_range():
    params = load_vehicle("tiltrotor")
    assert load_config("flight_tiltrotor").flight.thrust_range == "paper"
    for full, expected in ((False, params.hover_thrust_n + (params.thrust_max_n - params.thrust_min_n) / 2),
                           (True, params.thrust_max_n)):
        b = HoverBatch(params, HoverTask(), 2, FaultConfig(), Randomisation(),
                       FlightConditions(action_history=1, full_thrust=full))
        for i in range(2):
            b.seed(i, 10 + i)
        b.reset_envs(range(2))
        b.step(np.concatenate([np.ones((2, 4)), np.zeros((2, 4))], axis=1))
        np.testing.assert_allclose(b.vehicles.ctrl[:, :4], expected)


def test_a_full_thrust_policy_file_commands_the_whole_range_in_the_autopilot_and_onnxruntime(tmp_path):
    from learn.onnx_export import export_onnx

    params = load_vehicle("tiltrotor")
    actor = TiltActor(layout=LAYOUT)
    with torch.no_grad():
        actor.out.bias[:4] = 20.0          # the squashed mean is +1 on every rotor: the top of the range
    path = export_policy(actor, tmp_path / "full.npz", ground=True, thrust_range="full")
    paper_path = export_policy(actor, tmp_path / "paper.npz", ground=True)
    onnx_path, _error = export_onnx(path, tmp_path / "full.onnx")
    state = VehicleState(0.0, np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3),
                         tilt_rad=np.zeros(4))
    setpoint = Setpoint(position_m=np.array([0.0, 0.0, 1.0]))
    for policy in (NumpyActor.load(path), load_actor(onnx_path)):
        assert policy.thrust_range == "full"
        command = PolicyController(params, policy).update(state, setpoint, 0.01)
        np.testing.assert_allclose(command.thrust_n, params.thrust_max_n, rtol=1e-5)
    paper = NumpyActor.load(paper_path)
    assert paper.thrust_range == "paper" and "thrust_range" not in np.load(paper_path).files   # files as before
    command = PolicyController(params, paper).update(state, setpoint, 0.01)
    assert np.all(command.thrust_n < params.thrust_max_n - 3.0)


def test_training_with_full_thrust_writes_a_policy_file_that_says_so(tmp_path):
    from learn.export import export_trained_policy
    from learn.ppo import train

    cfg = load_config("flight_tiltrotor")
    cfg = dataclasses.replace(cfg, total_steps=8192, flight=dataclasses.replace(cfg.flight, full_thrust=True))
    result = train(load_vehicle("tiltrotor"), cfg, seed=0)
    policy = NumpyActor.load(export_trained_policy(result.agent.actor, tmp_path / "policy.npz", cfg.flight))
    assert policy.thrust_range == "full" and policy.ground and policy.layout == cfg.flight.layout
