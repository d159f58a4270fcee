"""One device choice, threaded through: the builders' agents, their networks, replay batches and acting.

The machine that runs these tests has no GPU, so the threading is shown with torch's ``meta``
device, on which tensors have shapes but no values: whatever is built for it must end up there.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch

import rl_course
from rl_course import ddpg, devices, dqn, pretrained, td3
from rl_course.buffers import ReplayBuffer
from rl_course.frame_buffers import FrameReplayBuffer
from rl_course.instructor import training
from rl_course.lessons import td3_bipedal
from rl_course.lessons.ddpg import deterministic_policy
from tests.test_agents import make_dqn


def test_the_default_device_is_the_gpu_when_torch_sees_one(monkeypatch):
    monkeypatch.delenv(devices.DEVICE_VARIABLE, raising=False)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert rl_course.default_device() == torch.device("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert rl_course.default_device() == torch.device("cpu")


def test_the_device_variable_chooses_and_a_wrong_one_is_named(monkeypatch):
    monkeypatch.setenv(devices.DEVICE_VARIABLE, "meta")
    assert rl_course.default_device() == torch.device("meta")
    monkeypatch.setenv(devices.DEVICE_VARIABLE, "gpu0")
    with pytest.raises(ValueError, match="'gpu0' is not a torch device"):
        rl_course.default_device()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setenv(devices.DEVICE_VARIABLE, "cuda")
    with pytest.raises(ValueError, match="asks for a GPU, but torch sees none"):
        rl_course.default_device()


def small(name, **changes):
    return {**pretrained.entry_of(name)["hyperparameters"], "buffer_size": 100, **changes}


@pytest.mark.parametrize("build", [
    lambda: dqn.build_dqn_agent(gym.make("CartPole-v1"), small("cartpole-dqn"), 1000, 0),
    lambda: ddpg.build_ddpg_agent(gym.make("Pendulum-v1"), small("pendulum-ddpg"), 1000, 0),
    lambda: td3.build_td3_agent(gym.make("Pendulum-v1"), small("bipedal-td3"), 1000, 0),
], ids=["dqn", "ddpg", "td3"])
def test_each_builder_puts_the_networks_and_the_replay_batches_on_the_default_device(build, monkeypatch):
    monkeypatch.setenv(devices.DEVICE_VARIABLE, "meta")
    agent = build()
    assert agent.device == torch.device("meta")
    for name, network in agent.networks.items():
        assert all(parameter.device.type == "meta" for parameter in network.parameters()), name
    env = agent.env
    observation, _ = env.reset(seed=0)
    for _ in range(3):
        action = env.action_space.sample()
        next_observation, reward, terminated, truncated, _ = env.step(action)
        agent.replay_buffer.add(observation, action, reward, next_observation, terminated, truncated)
        observation = next_observation
    batch = agent.replay_buffer.sample(2, np.random.default_rng(0))
    assert {tensor.device.type for tensor in vars(batch).values()} == {"meta"}


def test_a_frame_buffer_samples_onto_the_default_device(monkeypatch):
    monkeypatch.setenv(devices.DEVICE_VARIABLE, "meta")
    buffer = FrameReplayBuffer(10, (2, 2), 2)
    stack = np.zeros((2, 2, 2), dtype=np.uint8)
    buffer.add(stack, 0, 1.0, stack, False, False)
    assert buffer.sample(1, np.random.default_rng(0)).observations.device.type == "meta"
    assert ReplayBuffer(5, (3,)).device == torch.device("meta")


def test_the_agent_acts_on_observations_on_its_own_device():
    agent, seen = make_dqn(), []
    decide = agent.decide_agent_actions

    def recording(observation, exploring):
        seen.append((type(observation), observation.device, exploring))
        return decide(observation, exploring)
    agent.decide_agent_actions = recording
    agent.train(60, warmup_steps=50, progress=False)
    agent.evaluate([0])
    assert set(seen) == {(torch.Tensor, agent.device, True), (torch.Tensor, agent.device, False)}


def test_the_deterministic_policy_feeds_the_actor_on_its_device():
    actor = td3_bipedal.vector_networks(3, np.array([-2.0]), np.array([2.0]), [8])[0]
    seen = []
    actor.register_forward_pre_hook(lambda module, inputs: seen.append(inputs[0].device))
    action = deterministic_policy(actor)(np.zeros(3, dtype=np.float32))
    assert isinstance(action, np.ndarray) and action.shape == (1,)
    with pytest.raises(NotImplementedError):  # a meta tensor's values cannot be copied back: the actor ran there
        deterministic_policy(actor.to("meta"))(np.zeros(3, dtype=np.float32))
    assert seen == [torch.device("cpu"), torch.device("meta")]


def test_the_registry_s_hardware_line_names_the_gpu_a_run_trains_on(monkeypatch):
    monkeypatch.delenv(devices.DEVICE_VARIABLE, raising=False)
    assert training.hardware().endswith("no GPU") or not torch.cuda.is_available()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda device=None: "NVIDIA H100")
    assert training.hardware().endswith("GPU NVIDIA H100")
