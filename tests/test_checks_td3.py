"""The notebook-05 checks: each accepts TD3's solution and names each typical mistake."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from rl_course import check, networks
from rl_course.lessons import td3_carracing
from rl_course.lessons.ddpg import actor_loss

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


def test_the_library_solutions_pass(capsys):
    check.smoothed_target_action(td3_carracing.smoothed_target_action)
    check.clipped_double_q_target(td3_carracing.clipped_double_q_target)
    check.exploration_action(td3_carracing.exploration_action)
    check.td3_update(td3_carracing.TD3Agent)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4 and all(line.startswith("✔ ") for line in lines)


def bounded(action, actor):
    return torch.max(torch.min(action, actor.action_high), actor.action_low)


def one_noise_per_sample(actor, s, sigma, c):
    action = actor(s)
    noise = (torch.randn(len(action), 1) * sigma).clamp(-c, c)  # shared by the sample's action dimensions
    return bounded(action + noise, actor)


# the mistakes the smoothed_target_action check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda actor, s, sigma, c: actor(s), "no noise was added"),
    (lambda actor, s, sigma, c: bounded(actor(s) + torch.randn_like(actor(s)) * sigma, actor), "clip the noise itself"),
    (lambda actor, s, sigma, c: actor(s) + (torch.randn_like(actor(s)) * sigma).clamp(-c, c),
     "leave the action bounds"),
    (lambda actor, s, sigma, c: bounded(actor(s) + (torch.randn(actor(s).shape[1]) * sigma).clamp(-c, c), actor),
     "the same noise is added to many samples"),
    (lambda actor, s, sigma, c: bounded(actor(s) + (torch.randn_like(actor(s)) * c).clamp(-c, c), actor),
     "standard deviation"),
    (one_noise_per_sample, "the same noise in every action dimension"),
    (lambda actor, s, sigma, c: bounded(actor(s) + (torch.rand_like(actor(s)) * sigma).clamp(-c, c), actor),
     "standard deviation"),
    (lambda actor, s, sigma, c: (actor(s) + (torch.randn_like(actor(s)) * sigma).clamp(-c, c)).clamp(-1, 1),
     "leave the action bounds"),
])
def test_smoothing_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.smoothed_target_action(mistake)


def q_target(combine, mask=lambda batch: batch.terminated, discount=True, states="next_observations", actions=None):
    def target(batch, critic1, critic2, next_actions, gamma):
        s, a = getattr(batch, states), batch.actions if actions == "stored" else next_actions
        with torch.no_grad():
            next_q = combine(critic1(s, a), critic2(s, a))
        return batch.rewards + (gamma if discount else 1) * (1 - mask(batch)) * next_q
    return target


def target_with_gradient(batch, critic1, critic2, next_actions, gamma):
    next_q = torch.min(critic1(batch.next_observations, next_actions), critic2(batch.next_observations, next_actions))
    return batch.rewards + gamma * (1 - batch.terminated) * next_q


def adds_to_the_rewards_in_place(batch, critic1, critic2, next_actions, gamma):
    targets = batch.rewards  # not a copy: += below writes into the batch
    targets += td3_carracing.clipped_double_q_target(batch, critic1, critic2, next_actions, gamma) - batch.rewards
    return targets


# the mistakes the clipped_double_q_target check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (q_target(torch.max), "takes the max"),
    (q_target(lambda q1, q2: (q1 + q2) / 2), "averages"),
    (q_target(lambda q1, q2: q1), "critic 1 only"),
    (q_target(torch.min, mask=lambda batch: batch.truncated), "masks with truncated"),
    (q_target(torch.min, mask=lambda batch: torch.zeros_like(batch.terminated)), "bootstraps from terminal states"),
    (q_target(lambda q1, q2: q2), "critic 2 only"),
    (q_target(torch.min, mask=lambda batch: torch.clamp(batch.terminated + batch.truncated, max=1)),
     "stops bootstrapping at truncation"),
    (q_target(torch.min, mask=lambda batch: 1 - batch.terminated), "the mask is reversed"),
    (q_target(torch.min, discount=False), "drops the discount"),
    (q_target(torch.min, states="observations"), "bootstraps from the current observations"),
    (q_target(torch.min, actions="stored"), "uses the stored actions"),
    (adds_to_the_rewards_in_place, "changed the batch's rewards in place"),
    (target_with_gradient, "carries a gradient"),
])
def test_clipped_double_q_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.clipped_double_q_target(mistake)


def mu(actor, observation):
    with torch.no_grad():
        return actor(torch.as_tensor(observation).unsqueeze(0))[0].numpy()


def with_gradient(actor, observation, noise, low, high):
    action = actor(torch.as_tensor(observation).unsqueeze(0))[0].detach().numpy()
    return np.clip(action + noise.sample(), low, high).astype(np.float32)


# the mistakes the exploration_action check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda actor, o, noise, low, high: mu(actor, o), "adds no noise"),
    (lambda actor, o, noise, low, high: mu(actor, o) + noise.sample(), "leave \\[low, high\\]"),
    (lambda actor, o, noise, low, high: np.clip(mu(actor, o) + noise.sample(), low, high), "return float32"),
    (lambda actor, o, noise, low, high: list(mu(actor, o)), "NumPy array of shape"),
    (lambda actor, o, noise, low, high: (np.clip(mu(actor, o), low, high) + noise.sample()).astype(np.float32),
     "after adding the noise"),
    (lambda actor, o, noise, low, high: np.clip(mu(actor, o) + noise.sample(), -1, 1).astype(np.float32),
     "clips to \\[-1, 1\\]"),
    (lambda actor, o, noise, low, high: mu(actor, o)[None] + noise.sample(), "NumPy array of shape"),
    (with_gradient, "torch.no_grad()"),
])
def test_exploration_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.exploration_action(mistake)


class EveryStepActor(td3_carracing.TD3Agent):
    def update_behavior_network(self):
        self.total_time_step, saved = 0, self.total_time_step  # the actor branch always runs
        losses = super().update_behavior_network()
        self.total_time_step = saved
        return losses


class ThroughCritic(td3_carracing.TD3Agent):
    """The reference update, with the actor's step replaced by ``actor_step``."""

    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        with torch.no_grad():
            next_actions = td3_carracing.smoothed_target_action(self.target_actor_net, batch.next_observations,
                                                      self.target_noise, self.noise_clip)
        targets = td3_carracing.clipped_double_q_target(batch, self.target_critic_net1, self.target_critic_net2,
                                                        next_actions, self.gamma)
        for critic, optimizer in ((self.critic_net1, self.critic_opt1), (self.critic_net2, self.critic_opt2)):
            td3_carracing.critic_step(critic, optimizer, batch, targets)
        if self.total_time_step % self.policy_delay == 0:
            loss = self.actor_step(batch.observations)
            self.actor_opt.zero_grad()
            loss.backward()
            self.actor_opt.step()
        return {}


class ActorThroughCritic2(ThroughCritic):
    def actor_step(self, observations):
        return (actor_loss(self.actor_net, self.critic_net2, observations)
                + self.saturation_penalty * networks.tanh_saturation(self.actor_net, observations))


class ActorWrongSign(ThroughCritic):
    def actor_step(self, observations):
        return (self.critic_net1(observations, self.actor_net(observations)).mean()
                + self.saturation_penalty * networks.tanh_saturation(self.actor_net, observations))


class WithoutSaturationPenalty(ThroughCritic):
    def actor_step(self, observations):
        return actor_loss(self.actor_net, self.critic_net1, observations)


class NoTargetUpdate(td3_carracing.TD3Agent):
    def update_target_network(self):
        pass


class TargetsMovedTwice(td3_carracing.TD3Agent):
    """Moves the targets itself, as well as the base class's update does after it."""

    def update_behavior_network(self):
        losses = super().update_behavior_network()
        self.update_target_network()
        return losses


class CriticOnce(ThroughCritic):
    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        targets = td3_carracing.clipped_double_q_target(batch, self.target_critic_net1, self.target_critic_net2,
                                              self.target_actor_net(batch.next_observations).detach(), self.gamma)
        loss = F.mse_loss(self.critic_net1(batch.observations, batch.actions), targets)
        self.critic_opt1.zero_grad()
        loss.backward()
        self.critic_opt1.step()
        return {}


class Unsmoothed(td3_carracing.TD3Agent):
    """Never smooths the target action, whatever its switch says."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.target_smoothing = False


class UpdateWith(td3_carracing.TD3Agent):
    """TD3's learning step with switches (class attributes) for the classic mistakes; as it is, it is right."""

    heeds_twin_q = True  # False: both critics and both target critics, whatever self.twin_q says
    heeds_target_smoothing = True  # False: smoothed next actions, whatever self.target_smoothing says
    second_target_when_single = False  # with twin_q False: still target critic 2 in the target
    delay = None  # the policy delay written in, instead of self.policy_delay
    target_critics = True  # False: the online critics in the target
    target_actor = True  # False: the online actor chooses the next actions
    online_actor_unsmoothed = False  # with target_smoothing False: the online actor chooses the next actions
    next_actions_in = "next_observations"  # "observations": the next actions chosen in the current states
    saturation_on = "observations"  # "next_observations": the saturation penalty on the next states
    actor_first = False  # the actor's step before the critics'
    written_in = False  # TD3's usual gamma, target noise and noise clip instead of the agent's
    second_batch = False  # the actor learns from a batch of its own, a second draw of the memory

    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        gamma, target_noise, noise_clip = (0.99, 0.2, 0.5) if self.written_in else (
            self.gamma, self.target_noise, self.noise_clip)
        if self.actor_first:
            self.actor_step(batch)
        chooser = self.target_actor_net if self.target_actor else self.actor_net
        if self.online_actor_unsmoothed and not self.target_smoothing:
            chooser = self.actor_net
        with torch.no_grad():
            if self.target_smoothing or not self.heeds_target_smoothing:
                next_actions = td3_carracing.smoothed_target_action(chooser, getattr(batch, self.next_actions_in),
                                                                    target_noise, noise_clip)
            else:
                next_actions = chooser(getattr(batch, self.next_actions_in))
        twin = self.twin_q or not self.heeds_twin_q
        first, second = ((self.target_critic_net1, self.target_critic_net2) if self.target_critics
                         else (self.critic_net1, self.critic_net2))
        second = second if twin or self.second_target_when_single else first
        targets = td3_carracing.clipped_double_q_target(batch, first, second, next_actions, gamma)
        td3_carracing.critic_step(self.critic_net1, self.critic_opt1, batch, targets)
        if twin:
            td3_carracing.critic_step(self.critic_net2, self.critic_opt2, batch, targets)
        if not self.actor_first:
            self.actor_step(self.replay_buffer.sample(self.batch_size, self.rng) if self.second_batch else batch)
        return {}

    def actor_step(self, batch):
        if self.total_time_step % (self.delay or self.policy_delay) == 0:
            loss = (actor_loss(self.actor_net, self.critic_net1, batch.observations) + self.saturation_penalty
                    * networks.tanh_saturation(self.actor_net, getattr(batch, self.saturation_on)))
            self.actor_opt.zero_grad()
            loss.backward()
            self.actor_opt.step()


def update_with(**switches):
    return type("Mistaken", (UpdateWith,), switches)


def test_update_with_no_switch_is_right(capsys):
    check.td3_update(UpdateWith)
    assert capsys.readouterr().out.startswith("✔ TD3Agent.update_behavior_network")


# the mistakes the td3_update check catches in update_behavior_network, and the phrase of its message
@pytest.mark.parametrize("agent_class, phrase", [
    (EveryStepActor, "the actor changed at step 1"),
    (ActorThroughCritic2, "actor_net differs from TD3's; the actor climbs critic 1"),
    (ActorWrongSign, "actor_net differs from TD3's; the actor climbs critic 1"),
    (WithoutSaturationPenalty, "actor_net differs from TD3's; .* plus self.saturation_penalty"),
    (NoTargetUpdate, "the target networks did not move"),
    (TargetsMovedTwice, "TD3BaseAgent.update already calls update_target_network after your update_behavior_network"),
    (CriticOnce, "critic_net2 did not change at step 1"),
    (Unsmoothed, "critic_net1 differs from TD3's; the critics learn from the clipped double-Q target with smoothed"),
    (update_with(heeds_twin_q=False), "with twin_q = False: critic_net2 changed at step 1"),
    (update_with(second_target_when_single=True), "with twin_q = False: after step 1, critic_net1 differs from TD3's; "
                                                  "with twin_q = False the target uses target critic 1"),
    (update_with(heeds_target_smoothing=False), "with target_smoothing = False: after step 2, critic_net1 differs"),
    (update_with(delay=2), "with policy_delay = 3: the actor changed at step 2, with policy_delay 3"),
    (update_with(target_critics=False), "after step 1, critic_net2 differs from TD3's; the critics learn"),
    (update_with(target_actor=False), "critic_net1 differs from TD3's; the critics learn"),
    (update_with(online_actor_unsmoothed=True), "with target_smoothing = False: after step 2, critic_net1 differs "
                                                "from TD3's; with target_smoothing = False the next actions are the "
                                                "target actor's"),
    (update_with(next_actions_in="observations"), "differs from TD3's; the critics learn"),
    (update_with(saturation_on="next_observations"), "actor_net differs from TD3's; the actor climbs critic 1"),
    (update_with(actor_first=True), "actor_net differs from TD3's; the actor climbs critic 1"),
    (update_with(written_in=True), "critic_net1 differs from TD3's; the critics learn"),
    (update_with(second_batch=True), "differs from TD3's; .* random draws, which the check replays in TD3's order: "
                                     "one batch per update"),
])
def test_update_mistakes_are_named(agent_class, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.td3_update(agent_class)


class DecideWith(td3_carracing.TD3Agent):
    """TD3's decide_agent_actions with switches (class attributes) for the classic mistakes."""

    acting = "actor_net"
    noise_when_evaluating = False
    swapped = False
    explores = True
    bounds = None  # the bounds written in, instead of the environment's
    no_grad = True
    batch_dimension = False

    def decide_agent_actions(self, observation, exploring):
        actor = getattr(self, self.acting)
        if (exploring != self.swapped and self.explores) or self.noise_when_evaluating:
            low, high = self.bounds or (self.env.action_space.low, self.env.action_space.high)
            return td3_carracing.exploration_action(actor, observation, self.noise, low, high)
        with torch.set_grad_enabled(not self.no_grad):
            action = actor(torch.as_tensor(observation).unsqueeze(0)).detach().numpy()
        return action if self.batch_dimension else action[0]


def decide_with(**switches):
    return type("Mistaken", (DecideWith,), switches)


def test_decide_with_no_switch_is_right(capsys):
    check.td3_update(DecideWith)
    assert capsys.readouterr().out.startswith("✔ TD3Agent.update_behavior_network")


# the mistakes the td3_update check catches in decide_agent_actions, and the phrase of its message
@pytest.mark.parametrize("agent_class, phrase", [
    (decide_with(acting="target_actor_net"), "exploring=False: acts with the target actor"),
    (decide_with(noise_when_evaluating=True), "exploring=False: explores with exploring=False too"),
    (decide_with(swapped=True), "exploring=False: the branches are swapped"),
    (decide_with(explores=False), "exploring=True: does not explore"),
    (decide_with(bounds=(-1, 1)), r"exploring=True: clips to \[-1, 1\]"),
    (decide_with(no_grad=False), "decide_agent_actions: run the actor under torch.no_grad()"),
    (decide_with(batch_dimension=True), r"shape \(action_dim,\) = \(1,\), got \(1, 1\)"),
])
def test_decision_mistakes_are_named(agent_class, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.td3_update(agent_class)


class CountsEveryGrassFrame(td3_carracing.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        on_grass = all(len(wheel.tiles) == 0 for wheel in self.env.unwrapped.car.wheels)
        self.frames_on_grass += on_grass  # never reset by a wheel on the track
        return (observation, reward - self.penalty * on_grass, terminated,
                truncated or self.frames_on_grass >= self.patience, info)


class AnyWheelOff(td3_carracing.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        off = any(len(wheel.tiles) == 0 for wheel in self.env.unwrapped.car.wheels)
        return observation, reward - self.penalty * off, terminated, truncated, info


class NeverCut(td3_carracing.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, _, info = super().step(action)
        return observation, reward, terminated, False, info


class NoReset(td3_carracing.GrassPenalty):
    def reset(self, **kwargs):
        return self.env.reset(**kwargs)


class CutOneFrameLate(td3_carracing.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, _truncated, info = td3_carracing.GrassPenalty.step(self, action)
        return observation, reward, terminated, self.frames_on_grass > self.patience, info


class DropsTheTimeLimit(td3_carracing.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, _, info = super().step(action)
        return observation, reward, terminated, self.frames_on_grass >= self.patience, info


class ReadsTheWrappedCar(td3_carracing.GrassPenalty):
    """Finds the car on the env it wraps, which works only when nothing stands between them."""

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        on_grass = all(len(wheel.tiles) == 0 for wheel in self.env.car.wheels)
        self.frames_on_grass = self.frames_on_grass + 1 if on_grass else 0
        return (observation, reward - self.penalty * on_grass, terminated,
                truncated or self.frames_on_grass >= self.patience, info)


class AddsThePenalty(td3_carracing.GrassPenalty):
    def step(self, action):
        observation, reward, terminated, truncated, info = super().step(action)
        on_grass = all(len(wheel.tiles) == 0 for wheel in self.env.unwrapped.car.wheels)
        return observation, reward + 2 * self.penalty * on_grass, terminated, truncated, info


# the mistakes the grass_penalty check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (CountsEveryGrassFrame, "not in a row"),
    (AnyWheelOff, "one wheel on the track is not on the grass"),
    (NeverCut, "must be truncated"),
    (NoReset, "reset must reset the count"),
    (CutOneFrameLate, "must be truncated"),
    (DropsTheTimeLimit, "keep the environment's own truncation"),
    (ReadsTheWrappedCar, "self.env.unwrapped.car"),
    (AddsThePenalty, "reward - penalty"),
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


def step_with(loss_fn=F.mse_loss, states="observations", zero_grad_before_step=False):
    def critic_step(critic, optimizer, batch, targets):
        loss = loss_fn(critic(getattr(batch, states), batch.actions), targets)
        if not zero_grad_before_step:
            optimizer.zero_grad()
        loss.backward()
        if zero_grad_before_step:
            optimizer.zero_grad()  # clears the gradient that backward() just computed
        optimizer.step()
        return loss.item()
    return critic_step


# the mistakes the critic_step check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (without_zero_grad, "call optimizer.zero_grad"),
    (without_step, "call optimizer.step"),
    (returns_the_tensor, "as a Python float"),
    (lambda critic, optimizer, batch, targets: td3_carracing.critic_step(critic, optimizer, batch, -targets),
     "after one step"),
    (step_with(zero_grad_before_step=True), r"zero_grad\(\) before loss.backward\(\), not between the two"),
    (step_with(loss_fn=F.smooth_l1_loss), "uses the Huber loss"),
    (step_with(loss_fn=lambda q, targets: F.mse_loss(q, targets, reduction="sum")), "sums the squared errors"),
    (step_with(states="next_observations"), "the observations the actions were taken in"),
])
def test_critic_step_mistakes_are_named(mistake, phrase):
    with pytest.raises(AssertionError, match=phrase):
        check.critic_step(mistake)
