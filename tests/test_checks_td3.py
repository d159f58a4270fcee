"""The notebook-05 checks: each accepts TD3's solution and names each typical mistake."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from rl_course import check, envs, td3
from rl_course.ddpg import actor_loss

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


def test_the_library_solutions_pass(capsys):
    check.smoothed_target_action(td3.smoothed_target_action)
    check.clipped_double_q_target(td3.clipped_double_q_target)
    check.exploration_action(td3.exploration_action)
    check.td3_update(td3.TD3Agent)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4 and all(line.startswith("✔ ") for line in lines)


def bounded(action, actor):
    return torch.max(torch.min(action, actor.action_high), actor.action_low)


@pytest.mark.parametrize("mistake, phrase", [
    (lambda actor, s, sigma, c: actor(s), "no noise was added"),
    (lambda actor, s, sigma, c: bounded(actor(s) + torch.randn_like(actor(s)) * sigma, actor), "clip the noise itself"),
    (lambda actor, s, sigma, c: actor(s) + (torch.randn_like(actor(s)) * sigma).clamp(-c, c), "leave the action bounds"),
    (lambda actor, s, sigma, c: bounded(actor(s) + (torch.randn(actor(s).shape[1]) * sigma).clamp(-c, c), actor),
     "the same noise is added to many samples"),
    (lambda actor, s, sigma, c: bounded(actor(s) + (torch.randn_like(actor(s)) * c).clamp(-c, c), actor),
     "standard deviation"),
])
def test_smoothing_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.smoothed_target_action(mistake)


def q_target(combine, mask=lambda batch: batch.terminated):
    def target(batch, critic1, critic2, next_actions, gamma):
        with torch.no_grad():
            next_q = combine(critic1(batch.next_observations, next_actions), critic2(batch.next_observations, next_actions))
        return batch.rewards + gamma * (1 - mask(batch)) * next_q
    return target


@pytest.mark.parametrize("mistake, phrase", [
    (q_target(torch.max), "takes the max"),
    (q_target(lambda q1, q2: (q1 + q2) / 2), "averages"),
    (q_target(lambda q1, q2: q1), "critic 1 only"),
    (q_target(torch.min, mask=lambda batch: batch.truncated), "masks with truncated"),
    (q_target(torch.min, mask=lambda batch: torch.zeros_like(batch.terminated)), "bootstraps from terminal states"),
])
def test_clipped_double_q_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.clipped_double_q_target(mistake)


def test_a_target_with_gradient_is_refused():
    def with_gradient(batch, critic1, critic2, next_actions, gamma):
        next_q = torch.min(critic1(batch.next_observations, next_actions), critic2(batch.next_observations, next_actions))
        return batch.rewards + gamma * (1 - batch.terminated) * next_q
    with pytest.raises(AssertionError, match="carries a gradient"):
        check.clipped_double_q_target(with_gradient)


def mu(actor, observation):
    with torch.no_grad():
        return actor(torch.as_tensor(observation).unsqueeze(0))[0].numpy()


@pytest.mark.parametrize("mistake, phrase", [
    (lambda actor, o, noise, low, high: mu(actor, o), "adds no noise"),
    (lambda actor, o, noise, low, high: mu(actor, o) + noise.sample(), "leave \\[low, high\\]"),
    (lambda actor, o, noise, low, high: np.clip(mu(actor, o) + noise.sample(), low, high), "return float32"),
    (lambda actor, o, noise, low, high: list(mu(actor, o)), "NumPy array of shape"),
])
def test_exploration_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.exploration_action(mistake)


class EveryStepActor(td3.TD3Agent):
    def update_behavior_network(self):
        self.total_time_step, saved = 0, self.total_time_step  # the actor branch always runs
        losses = super().update_behavior_network()
        self.total_time_step = saved
        return losses


class ThroughCritic(td3.TD3Agent):
    """The reference update, with the actor's step replaced by ``actor_step``."""

    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        with torch.no_grad():
            next_actions = td3.smoothed_target_action(self.target_actor_net, batch.next_observations,
                                                      self.target_noise, self.noise_clip)
        targets = td3.clipped_double_q_target(batch, self.target_critic_net1, self.target_critic_net2, next_actions,
                                              self.gamma)
        for critic, optimizer in ((self.critic_net1, self.critic_opt1), (self.critic_net2, self.critic_opt2)):
            td3.critic_step(critic, optimizer, batch, targets)
        if self.total_time_step % self.update_freq == 0:
            loss = self.actor_step(batch.observations)
            self.actor_opt.zero_grad()
            loss.backward()
            self.actor_opt.step()
        return {}


class ActorThroughCritic2(ThroughCritic):
    def actor_step(self, observations):
        return (actor_loss(self.actor_net, self.critic_net2, observations)
                + self.saturation_penalty * td3.tanh_saturation(self.actor_net, observations))


class ActorWrongSign(ThroughCritic):
    def actor_step(self, observations):
        return (self.critic_net1(observations, self.actor_net(observations)).mean()
                + self.saturation_penalty * td3.tanh_saturation(self.actor_net, observations))


class WithoutSaturationPenalty(ThroughCritic):
    def actor_step(self, observations):
        return actor_loss(self.actor_net, self.critic_net1, observations)


class NoTargetUpdate(td3.TD3Agent):
    def update_target_network(self):
        pass


class CriticOnce(ThroughCritic):
    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        targets = td3.clipped_double_q_target(batch, self.target_critic_net1, self.target_critic_net2,
                                              self.target_actor_net(batch.next_observations).detach(), self.gamma)
        loss = F.mse_loss(self.critic_net1(batch.observations, batch.actions), targets)
        self.critic_opt1.zero_grad()
        loss.backward()
        self.critic_opt1.step()
        return {}


class Unsmoothed(td3.TD3Agent):
    target_smoothing = False


@pytest.mark.parametrize("agent_class, phrase", [
    (EveryStepActor, "the actor changed at step 1"),
    (ActorThroughCritic2, "actor_net differs from TD3's; the actor climbs critic 1"),
    (ActorWrongSign, "actor_net differs from TD3's; the actor climbs critic 1"),
    (WithoutSaturationPenalty, "actor_net differs from TD3's; .* plus self.saturation_penalty"),
    (NoTargetUpdate, "the target networks did not move"),
    (CriticOnce, "critic_net2 did not change at step 1"),
    (Unsmoothed, "critic_net1 differs from TD3's; the critics learn from the clipped double-Q target with smoothed"),
])
def test_update_mistakes_are_named(agent_class, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.td3_update(agent_class)


class CountsEveryGrassFrame(envs.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        on_grass = all(len(wheel.tiles) == 0 for wheel in self.env.unwrapped.car.wheels)
        self.frames_on_grass += on_grass  # never reset by a wheel on the track
        return (observation, reward - self.penalty * on_grass, terminated,
                truncated or self.frames_on_grass >= self.patience, info)


class AnyWheelOff(envs.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        off = any(len(wheel.tiles) == 0 for wheel in self.env.unwrapped.car.wheels)
        return observation, reward - self.penalty * off, terminated, truncated, info


class NeverCut(envs.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, _, info = super().step(action)
        return observation, reward, terminated, False, info


class NoReset(envs.GrassPenalty):
    def reset(self, **kwargs):
        return self.env.reset(**kwargs)


@pytest.mark.parametrize("mistake, phrase", [
    (CountsEveryGrassFrame, "not in a row"),
    (AnyWheelOff, "one wheel on the track is not on the grass"),
    (NeverCut, "must be truncated"),
    (NoReset, "reset must reset the count"),
])
def test_grass_penalty_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.grass_penalty(mistake)


def without_zero_grad(critic, optimizer, batch, targets):
    loss = F.mse_loss(critic(batch.observations, batch.actions), targets)
    loss.backward()
    optimizer.step()
    return loss.item()


def without_step(critic, optimizer, batch, targets):
    loss = F.mse_loss(critic(batch.observations, batch.actions), targets)
    optimizer.zero_grad()
    loss.backward()
    return loss.item()


def returns_the_tensor(critic, optimizer, batch, targets):
    loss = F.mse_loss(critic(batch.observations, batch.actions), targets)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return loss


@pytest.mark.parametrize("mistake, phrase", [
    (without_zero_grad, "call optimizer.zero_grad"),
    (without_step, "call optimizer.step"),
    (returns_the_tensor, "as a Python float"),
    (lambda critic, optimizer, batch, targets: td3.critic_step(critic, optimizer, batch, -targets), "after one step"),
])
def test_critic_step_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.critic_step(mistake)
