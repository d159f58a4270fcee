"""Networks check their inputs and have the published shapes; noise is seeded and resettable."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from rl_course.lessons import td3_carracing
from rl_course.lessons.ddpg import actor_loss
from rl_course.lessons.dqn_cartpole import soft_update
from rl_course.lessons.dqn_pong import NatureCNN
from rl_course.network_blocks import mlp
from rl_course.networks import Actor, Critic, PixelActor, PixelCritic
from rl_course.noise import GaussianNoise, OrnsteinUhlenbeckNoise


def test_nature_cnn_has_the_papers_layers():
    net = NatureCNN(6)
    convs = [net.conv1, net.conv2, net.conv3]
    assert [(c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (32, (8, 8), (4, 4)), (64, (4, 4), (2, 2)), (64, (3, 3), (1, 1))]
    assert [(m.in_features, m.out_features) for m in (net.fc1, net.fc2)] == [(3136, 512), (512, 6)]
    frames = torch.randint(0, 256, (2, 4, 84, 84), dtype=torch.uint8)
    assert net(frames).shape == (2, 6)
    first_layer_input = {}
    net.conv1.register_forward_pre_hook(lambda module, args: first_layer_input.setdefault("x", args[0]))
    net(frames)
    assert torch.equal(first_layer_input["x"], frames.float() / 255)  # uint8 is scaled inside


@pytest.mark.parametrize("frames, message", [
    (torch.zeros(4, 84, 84, dtype=torch.uint8), r"\(batch, 4, 84, 84\), got \(4, 84, 84\); add the batch"),
    (torch.zeros(1, 84, 84, 4, dtype=torch.uint8), r"got \(1, 84, 84, 4\)"),
])
def test_nature_cnn_says_what_input_it_expected(frames, message):
    with pytest.raises(ValueError, match=message):
        NatureCNN(6)(frames)


def test_actor_respects_the_action_box_and_critic_returns_one_value_per_pair():
    low, high = np.array([-1.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0])
    actor = Actor(5, low, high, hidden=(16,))
    with torch.no_grad():
        actor.body[-1].bias.fill_(100.0)  # saturate the tanh: actions at the upper bounds
    assert torch.allclose(actor(torch.zeros(2, 5)), torch.tensor([[1.0, 1.0, 1.0]] * 2))
    critic = Critic(5, 3, hidden=(16,))
    assert critic(torch.zeros(7, 5), torch.zeros(7, 3)).shape == (7,)
    with pytest.raises(ValueError, match=r"Critic \(actions\) expects input of shape \(batch, 3\)"):
        critic(torch.zeros(7, 5), torch.zeros(7, 2))


def test_pixel_actor_and_critic_take_uint8_stacks():
    frames = torch.randint(0, 256, (3, 4, 64, 64), dtype=torch.uint8)
    actions = PixelActor(np.array([-1.0, 0, 0]), np.array([1.0, 1, 1]))(frames)
    assert actions.shape == (3, 3) and (actions[:, 1:] >= 0).all()
    assert PixelCritic(3)(frames, actions).shape == (3,)


def test_a_pixel_actor_on_a_critics_encoder_leaves_it_to_the_critic():
    from rl_course.agents import parameters_not_in


    critic = PixelCritic(3)
    actor = PixelActor(np.array([-1.0, 0, 0]), np.array([1.0, 1, 1]), encoder=critic.encoder)
    own = parameters_not_in(actor, critic)
    assert len(own) == len(list(actor.body.parameters())) and critic.encoder is actor.encoder
    frames = torch.randint(0, 256, (5, 4, 64, 64), dtype=torch.uint8)
    actor_loss(actor, critic, frames).backward()
    # the actor's loss reaches the encoder only through the critic's own path, never the actor's
    through_critic = [p.grad.clone() for p in critic.encoder.parameters()]
    critic.zero_grad()
    critic(frames, actor(frames).detach()).sum().backward()
    assert all(torch.allclose(a, -b / 5, atol=1e-6)
               for a, b in zip(through_critic, (p.grad for p in critic.encoder.parameters())))
    assert all(p.grad is not None for p in own)


def test_mlp_needs_two_sizes():
    assert len(mlp([3, 4, 5])) == 3
    with pytest.raises(ValueError, match="at least input and output sizes"):
        mlp([3])


def test_gaussian_noise_is_seeded():
    a, b = GaussianNoise(4, 0.1, seed=1), GaussianNoise(4, 0.1, seed=1)
    samples = np.array([a.sample() for _ in range(2000)])
    assert np.array_equal(samples[0], b.sample()) and samples.shape == (2000, 4)
    assert abs(samples.std() - 0.1) < 0.01 and abs(samples.mean()) < 0.01


def test_ornstein_uhlenbeck_noise_is_correlated_seeded_and_resets():
    noise = OrnsteinUhlenbeckNoise(2, sigma=0.3, seed=0)
    path = np.array([noise.sample() for _ in range(5000)])
    lag_one = np.corrcoef(path[:-1, 0], path[1:, 0])[0, 1]
    assert lag_one > 0.9  # consecutive values are close: temporally correlated
    noise.reset()
    assert np.array_equal(noise.state, np.zeros(2))
    again = OrnsteinUhlenbeckNoise(2, sigma=0.3, seed=0)
    assert np.array_equal(again.sample(), path[0])


def pixel_td3(seed=0):
    """A pixel TD3 agent on random 64x64 stacks, its memory filled, ready to learn."""
    from rl_course.frame_buffers import FrameReplayBuffer
    torch.manual_seed(seed)
    low, high = np.array([-1.0, 0.0, 0.0]), np.array([1.0, 1.0, 0.2])
    critic1, critic2 = PixelCritic(3), PixelCritic(3)
    actor = PixelActor(low, high, encoder=critic1.encoder)
    env = gym.make("CarRacing-v3")  # only its action space is read: no step is taken
    buffer = FrameReplayBuffer(300, (64, 64), 4, action_shape=(3,), action_dtype=np.float32)
    rng = np.random.default_rng(seed)
    stack = rng.integers(256, size=(4, 64, 64), dtype=np.uint8)
    for t in range(200):
        following = np.concatenate([stack[1:], rng.integers(256, size=(1, 64, 64), dtype=np.uint8)])
        buffer.add(stack, rng.uniform(low, high).astype(np.float32), float(rng.normal()), following, t % 50 == 49,
                   False)
        stack = following
    agent = td3_carracing.TD3Agent(env, buffer, actor, critic1, critic2, GaussianNoise(3, 0.1, seed), seed,
                                   batch_size=16, saturation_penalty=0.1)
    return agent


def test_remembered_encodings_and_conversions_change_no_learned_value():
    """The actor and critic 1 encode each batch once: the weights after 6 learning steps are those without it."""
    from contextlib import nullcontext

    from rl_course import network_blocks
    weights = {}
    for remembering in (True, False):
        agent = pixel_td3()
        calls = []
        # B023: the hook is on this iteration's agent, so it runs within this iteration only
        agent.critic_net1.encoder.register_forward_hook(lambda module, inputs, output: calls.append(1))  # noqa: B023
        with nullcontext() if remembering else network_blocks.nothing_remembered():
            for step in range(1, 7):
                agent.total_time_step = step
                agent.update()
        weights[remembering] = {(name, key): value.clone() for name, network in agent.networks.items()
                                for key, value in network.state_dict().items()}
        # per learning step: critic 1's own step, and every other step the actor's (actor, critic 1, saturation)
        assert len(calls) == (6 + 3 if remembering else 6 + 3 * 3), len(calls)
    assert all(torch.equal(weights[True][key], weights[False][key]) for key in weights[True])


def test_within_a_learning_step_an_encoding_is_not_reused_after_the_frames_or_the_weights_change():
    from rl_course.network_blocks import one_learning_step
    torch.manual_seed(0)
    critic = PixelCritic(3)
    frames = torch.randint(0, 256, (2, 4, 64, 64), dtype=torch.uint8)
    with one_learning_step():
        first = critic.encode(frames)
        assert critic.encode(frames) is first
        frames[0, 0, 0, 0] += 1  # the frames changed in place
        second = critic.encode(frames)
        assert second is not first
        with torch.no_grad():
            critic.encoder[0].weight.mul_(1.01)  # a soft update's kind of change
        assert critic.encode(frames) is not second
        optimizer = torch.optim.Adam(critic.parameters(), fused=True)  # fused Adam counts no new version
        third = critic.encode(frames)
        critic(frames, torch.zeros(2, 3)).sum().backward()
        optimizer.step()
        assert critic.encode(frames) is not third
        assert critic.encode(frames.clone()) is not critic.encode(frames)  # another tensor, equal or not
    assert critic.encode(frames) is not critic.encode(frames)  # outside a learning step nothing is remembered


def _write_through_data(network, source):
    for parameter, new in zip(network.parameters(), source.parameters()):
        parameter.data = new.data.clone()  # no version counted: what older soft-update code does


def _write_through_data_in_place(network, source):
    for parameter, new in zip(network.parameters(), source.parameters()):
        parameter.data.copy_(new.data)


def _write_in_place_without_gradient(network, source):
    with torch.no_grad():
        for parameter, new in zip(network.parameters(), source.parameters()):
            parameter.copy_(new)


def _write_by_state_dict(network, source):
    network.load_state_dict(source.state_dict())


def _write_by_vector(network, source):
    torch.nn.utils.vector_to_parameters(torch.nn.utils.parameters_to_vector(source.parameters()).detach(),
                                        network.parameters())


@pytest.mark.parametrize("write", [_write_through_data, _write_through_data_in_place, _write_in_place_without_gradient,
                                   _write_by_state_dict, _write_by_vector])
def test_weights_written_between_learning_steps_any_way_are_the_ones_the_next_step_encodes_with(write):
    from rl_course.network_blocks import one_learning_step
    torch.manual_seed(0)
    critic, other = PixelCritic(3), PixelCritic(3)
    frames = torch.randint(0, 256, (2, 4, 64, 64), dtype=torch.uint8)
    with one_learning_step():
        before = critic.encode(frames)
    write(critic, other)
    with one_learning_step():
        after = critic.encode(frames)
    assert torch.equal(after, other.encode(frames)) and not torch.equal(after, before)


def test_an_encoding_is_not_reused_after_a_backward_pass_through_it():
    torch.manual_seed(0)
    critic = PixelCritic(3)
    frames = torch.randint(0, 256, (2, 4, 64, 64), dtype=torch.uint8)
    first = critic.encode(frames)
    critic(frames, torch.zeros(2, 3)).sum().backward()  # frees the graph behind the features
    critic(frames, torch.ones(2, 3)).sum().backward()  # so this encodes again, and can go back through it
    assert critic.encode(frames) is not first


def test_the_target_actor_reads_target_critic_1s_encoder_and_learns_as_with_a_copy_of_its_own():
    """Both copies of critic 1's encoder always held the same weights: sharing one changes no value."""
    import copy


    shared, separate = pixel_td3(), pixel_td3()
    assert shared.target_actor_net.encoder is shared.target_critic_net1.encoder
    separate.target_actor_net.encoder = copy.deepcopy(separate.target_critic_net1.encoder)

    def update_every_target():  # what the targets did with an encoder each
        if separate.total_time_step % separate.policy_delay == 0:
            for target, source in [(separate.target_actor_net, separate.actor_net),
                                   (separate.target_critic_net1, separate.critic_net1),
                                   (separate.target_critic_net2, separate.critic_net2)]:
                soft_update(target, source, separate.tau)
    separate.update_target_network = update_every_target
    for agent in (shared, separate):
        torch.manual_seed(1)  # the target smoothing's noise: the same draws for both
        for step in range(1, 7):
            agent.total_time_step = step
            agent.update()
    for name, network in shared.networks.items():
        for key, value in network.state_dict().items():
            assert torch.equal(value, separate.networks[name].state_dict()[key]), (name, key)
