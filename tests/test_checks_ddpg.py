"""Each notebook-04 check passes the right solution and names each typical mistake."""

import copy

import numpy as np
import pytest
import torch

from rl_course import check
from rl_course.lessons import ddpg, dqn_cartpole
from tests.conftest import caught

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without



@pytest.mark.parametrize("check_function, solution", [
    (check.squash_to_bounds, ddpg.squash_to_bounds), (check.critic_value, ddpg.critic_value),
    (check.ddpg_target, ddpg.ddpg_target), (check.actor_loss, ddpg.actor_loss),
    (check.soft_update, dqn_cartpole.soft_update), (check.ou_step, ddpg.ou_step),
])
def test_each_check_accepts_the_solution(check_function, solution, capsys):
    check_function(solution)
    assert capsys.readouterr().out.startswith("✔ ")


# the mistakes the squash_to_bounds check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda raw, low, high: low + (raw + 1) * (high - low) / 2, "outside the bounds"),
    (lambda raw, low, high: torch.clamp(raw, low, high), "clamping has zero gradient"),
    (lambda raw, low, high: torch.tanh(raw) * high, "scales tanh by high only"),
    (lambda raw, low, high: ddpg.squash_to_bounds(raw, low, high).detach(), "carry no gradient"),
    (lambda raw, low, high: low + torch.sigmoid(raw) * (high - low), "squashes with a sigmoid"),
    (lambda raw, low, high: ddpg.squash_to_bounds(torch.tanh(raw), low, high), "squashes twice"),
    (lambda raw, low, high: low + (torch.tanh(raw) + 1) * (high - low), "mind the / 2"),
    (lambda raw, low, high: torch.tanh(raw) * (high - low) / 2, "the + low"),
])
def test_squash_to_bounds_names_the_mistake(mistake, phrase):
    caught(check.squash_to_bounds, mistake, phrase)


# the mistakes the critic_value check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda body, obs, act: body(torch.cat([obs, act], dim=1)), "shape (6,)"),
    (lambda body, obs, act: body(torch.cat([act, obs], dim=1)).squeeze(1), "puts the action before the state"),
    (lambda body, obs, act: body(torch.cat([obs, act], dim=1)).squeeze(), "on a batch of one"),
])
def test_critic_value_names_the_mistake(mistake, phrase):
    caught(check.critic_value, mistake, phrase)


def target_with(mask=lambda b: 1 - b.terminated, action=None, no_grad=True, discount=True, states="next_observations"):
    def ddpg_target(batch, target_actor, target_critic, gamma):
        with torch.set_grad_enabled(not no_grad):
            s = getattr(batch, states)
            a = batch.actions if action == "stored" else target_actor(s)
            return batch.rewards + (gamma if discount else 1) * mask(batch) * target_critic(s, a)
    return ddpg_target


def adds_to_the_rewards_in_place(batch, target_actor, target_critic, gamma):
    targets = batch.rewards  # not a copy: += below writes into the batch
    targets += ddpg.ddpg_target(batch, target_actor, target_critic, gamma) - batch.rewards
    return targets


# the mistakes the ddpg_target check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (target_with(mask=lambda b: 1), "bootstraps from terminal states"),
    (target_with(mask=lambda b: 1 - torch.clamp(b.terminated + b.truncated, max=1)),
     "stops bootstrapping at truncation"),
    (target_with(action="stored"), "uses the stored action"),
    (target_with(no_grad=False), "carries a gradient"),
    (target_with(mask=lambda b: 1 - b.truncated), "masks with truncated instead of terminated"),
    (target_with(mask=lambda b: b.terminated), "the mask is reversed"),
    (target_with(discount=False), "drops the discount"),
    (target_with(states="observations"), "bootstraps from the current observations"),
    (adds_to_the_rewards_in_place, "changed the batch's rewards in place"),
])
def test_ddpg_target_names_the_mistake(mistake, phrase):
    caught(check.ddpg_target, mistake, phrase)


def without_gradient(actor, critic, observations):
    with torch.no_grad():
        return ddpg.actor_loss(actor, critic, observations)


# the mistakes the actor_loss check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda actor, critic, obs: critic(obs, actor(obs)).mean(), "wrong sign"),
    (lambda actor, critic, obs: -critic(obs, actor(obs)).sum(), "sums over the batch"),
    (lambda actor, critic, obs: -critic(obs, actor(obs).detach()).mean(), "no gradient reaches the actor"),
    (lambda actor, critic, obs: -critic(obs, actor(obs)), "scalar tensor"),
    (without_gradient, "no gradient reaches the actor"),
    (lambda actor, critic, obs: ddpg.actor_loss(actor, critic, obs).item(), "scalar tensor"),
])
def test_actor_loss_names_the_mistake(mistake, phrase):
    caught(check.actor_loss, mistake, phrase)


def tau_reversed(target, source, tau):
    dqn_cartpole.soft_update(target, source, 1 - tau)


def updates_source(target, source, tau):
    dqn_cartpole.soft_update(source, target, tau)


def hard(target, source, tau):
    target.load_state_dict(source.state_dict())


def returns_new(target, source, tau):
    new = copy.deepcopy(target)
    dqn_cartpole.soft_update(new, source, tau)
    return new


def with_gradients(target, source, tau):
    for t, s in zip(target.parameters(), source.parameters()):
        t.requires_grad_(True)
        t.data = tau * s.data + (1 - tau) * t.data


def first_parameter_only(target, source, tau):
    with torch.no_grad():
        for target_parameter, parameter in zip(target.parameters(), source.parameters()):
            target_parameter.lerp_(parameter, tau)
            return  # indented one level too far: the loop ends after the first parameter


def rebinds(target, source, tau):
    for target_parameter, parameter in zip(target.parameters(), source.parameters()):
        target_parameter = tau * parameter + (1 - tau) * target_parameter  # only the loop's name changes


# the mistakes the soft_update check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (tau_reversed, "tau the wrong way round"), (updates_source, "changed the source"),
    (hard, "a hard update"), (returns_new, "in place"), (with_gradients, "require gradients"),
    (first_parameter_only, "did not move"), (rebinds, "the target did not change"),
])
def test_soft_update_names_the_mistake(mistake, phrase):
    caught(check.soft_update, mistake, phrase)


# the mistakes the ou_step check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda x, theta, mu, sigma, dt, rng: x + theta * (mu - x) * dt + sigma * rng.normal(size=x.shape), "sqrt(dt)"),
    (lambda x, theta, mu, sigma, dt, rng: x + theta * (mu - x) * dt + sigma * dt * rng.normal(size=x.shape),
     "scales the noise by dt"),
    (lambda x, theta, mu, sigma, dt, rng: x - theta * (mu - x) * dt + sigma * np.sqrt(dt) * rng.normal(size=x.shape),
     "pushes away from mu"),
    (lambda x, theta, mu, sigma, dt, rng: x + sigma * np.sqrt(dt) * rng.normal(size=x.shape), "forgets the drift"),
    (lambda x, theta, mu, sigma, dt, rng: x + theta * (mu - x) + sigma * np.sqrt(dt) * rng.normal(size=x.shape),
     "does not scale the drift by dt"),
    (lambda x, theta, mu, sigma, dt, rng: x + theta * (mu - x) * dt + sigma * np.sqrt(dt) * rng.normal(),
     "one normal number for all dimensions"),
    (lambda x, theta, mu, sigma, dt, rng: (x + theta * (mu - x) * dt
                                           + sigma * np.sqrt(dt) * np.random.normal(size=x.shape)),
     "from the rng argument"),
])
def test_ou_step_names_the_mistake(mistake, phrase):
    caught(check.ou_step, mistake, phrase)
