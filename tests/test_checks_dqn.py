"""Each notebook-02 check passes the right solution and names each typical mistake."""

import copy
from dataclasses import replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from rl_course import check
from rl_course.lessons import dqn_cartpole
from tests.conftest import caught

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


# ----------------------------------------------------------------- acting
def test_epsilon_greedy_action_accepts_the_solution(capsys):
    check.epsilon_greedy_action(dqn_cartpole.epsilon_greedy_action)
    assert capsys.readouterr().out.startswith("✔ epsilon_greedy_action")


def test_epsilon_greedy_action_is_handed_a_tensor_as_the_agent_hands_it():
    def from_numpy(q_net, observation, epsilon, rng):  # passes on arrays, crashes in the agent's training loop
        if rng.random() < epsilon:
            return int(rng.integers(q_net.n_actions))
        with torch.no_grad():
            return int(q_net(torch.from_numpy(observation).unsqueeze(0)).argmax())
    caught(check.epsilon_greedy_action, from_numpy, "tensor(shape=(4,), dtype=torch.float32)", "TypeError")


def with_grad(q_net, observation, epsilon, rng):
    if rng.random() < epsilon:
        return int(rng.integers(q_net.n_actions))
    return int(q_net(torch.as_tensor(observation).unsqueeze(0)).argmax())


def returns_tensor(q_net, observation, epsilon, rng):
    with torch.no_grad():
        return q_net(torch.as_tensor(observation).unsqueeze(0)).argmax()


def argmin(q_net, observation, epsilon, rng):
    with torch.no_grad():
        return int(q_net(torch.as_tensor(observation).unsqueeze(0)).argmin())


def reversed_epsilon(q_net, observation, epsilon, rng):
    return dqn_cartpole.epsilon_greedy_action(q_net, observation, 1 - epsilon, rng)


def torch_random(q_net, observation, epsilon, rng):
    if torch.rand(1).item() < epsilon:
        return int(torch.randint(q_net.n_actions, (1,)))
    return dqn_cartpole.epsilon_greedy_action(q_net, observation, 0.0, rng)


def no_batch_dimension(q_net, observation, epsilon, rng):
    with torch.no_grad():
        return int(q_net(torch.as_tensor(observation)).argmax())


def two_actions(q_net, observation, epsilon, rng):  # CartPole's number of actions, written in
    if rng.random() < epsilon:
        return int(rng.integers(2))
    return dqn_cartpole.epsilon_greedy_action(q_net, observation, 0.0, rng)


def fresh_generator(q_net, observation, epsilon, rng):
    return dqn_cartpole.epsilon_greedy_action(q_net, observation, epsilon, np.random.default_rng())


# the mistakes the epsilon_greedy_action check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (with_grad, "torch.no_grad()"),
    (returns_tensor, "as a Python int"),
    (argmin, "smallest Q-value"),
    (reversed_epsilon, "comparison with epsilon is reversed"),
    (torch_random, "from the rng argument"),
    (no_batch_dimension, "add the batch dimension"),
    (two_actions, "q_net.n_actions"),
    (fresh_generator, "from the rng argument"),
])
def test_epsilon_greedy_action_names_the_mistake(mistake, phrase):
    caught(check.epsilon_greedy_action, mistake, phrase)


# ----------------------------------------------------------------- targets
def target_from(next_value, mask):
    def target(batch, target_q_net, gamma):
        with torch.no_grad():
            return batch.rewards + gamma * mask(batch) * next_value(target_q_net(batch.next_observations))
    return target


best = lambda q: q.max(dim=1).values
continuing = lambda b: 1 - b.terminated


def test_td_target_accepts_the_solution(capsys):
    check.td_target(dqn_cartpole.td_target)
    assert "✔ td_target" in capsys.readouterr().out


def with_gradient(batch, target_q_net, gamma):
    return batch.rewards + gamma * (1 - batch.terminated) * target_q_net(batch.next_observations).max(dim=1).values


def keeps_dimension(batch, target_q_net, gamma):
    return dqn_cartpole.td_target(batch, target_q_net, gamma).unsqueeze(1)


def from_the_current_observations(batch, target_q_net, gamma):
    return dqn_cartpole.td_target(replace(batch, next_observations=batch.observations), target_q_net, gamma)


def adds_to_the_rewards_in_place(batch, target_q_net, gamma):
    targets = batch.rewards  # not a copy: += below writes into the batch
    with torch.no_grad():
        targets += gamma * (1 - batch.terminated) * target_q_net(batch.next_observations).max(dim=1).values
    return targets


def returns_an_array(batch, target_q_net, gamma):
    return dqn_cartpole.td_target(batch, target_q_net, gamma).numpy()


# the mistakes the td_target check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (target_from(best, lambda b: 1), "bootstraps from terminal states"),
    (target_from(best, lambda b: 1 - torch.clamp(b.terminated + b.truncated, max=1)),
     "stops bootstrapping at truncation"),
    (target_from(best, lambda b: 1 - b.truncated), "masks with truncated instead of terminated"),
    (target_from(best, lambda b: b.terminated), "the mask is reversed"),
    (target_from(lambda q: q.mean(dim=1), continuing), "uses the mean"),
    (target_from(lambda q: q.min(dim=1).values, continuing), "uses the min"),
    (lambda b, net, gamma: dqn_cartpole.td_target(b, net, 1.0), "drops the discount"),
    (with_gradient, "carries a gradient"),
    (keeps_dimension, "must have shape (12,)"),
    (target_from(lambda q: q.max(dim=1).indices, continuing), "the indices of the best actions"),
    (target_from(best, lambda b: 1 - b.terminated - b.truncated), "stops bootstrapping at truncation"),
    (from_the_current_observations, "bootstraps from the current observations"),
    (adds_to_the_rewards_in_place, "changed the batch's rewards in place"),
    (returns_an_array, "return a torch tensor"),
])
def test_td_target_names_the_mistake(mistake, phrase):
    caught(check.td_target, mistake, phrase)


def test_double_dqn_target_accepts_the_solution(capsys):
    check.double_dqn_target(dqn_cartpole.double_dqn_target)
    assert "✔ double_dqn_target" in capsys.readouterr().out


def double_from(chooser, valuer, mask=continuing, discount=True, no_grad=True, states="next_observations"):
    def target(batch, q_net, target_q_net, gamma):
        with torch.set_grad_enabled(not no_grad):
            nets = {"online": q_net, "target": target_q_net}
            a = nets[chooser](getattr(batch, states)).argmax(dim=1, keepdim=True)
            value = nets[valuer](getattr(batch, states)).gather(1, a).squeeze(1)
            return batch.rewards + (gamma if discount else 1) * mask(batch) * value
    return target


# the mistakes the double_dqn_target check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (double_from("target", "target"), "plain DQN target"),
    (double_from("online", "online"), "both chooses and values"),
    (double_from("target", "online"), "networks are swapped"),
    (double_from("online", "target", mask=lambda b: 1), "bootstraps from terminal states"),
    (double_from("online", "target", mask=lambda b: 1 - torch.clamp(b.terminated + b.truncated, max=1)),
     "stops bootstrapping at truncation"),
    (double_from("online", "target", mask=lambda b: 1 - b.truncated), "masks with truncated instead of terminated"),
    (double_from("online", "target", mask=lambda b: b.terminated), "the mask is reversed"),
    (double_from("online", "target", discount=False), "drops the discount"),
    (double_from("online", "target", no_grad=False), "carries a gradient"),
    (double_from("online", "target", states="observations"), "bootstraps from the current observations"),
])
def test_double_dqn_target_names_the_mistake(mistake, phrase):
    caught(check.double_dqn_target, mistake, phrase)


# ----------------------------------------------------------------- update step
def update(*, zero_grad=True, clip=True, gather=True, loss_fn=F.smooth_l1_loss, item=True, step=True,
           zero_grad_before_step=False, states="observations", clip_grad=nn.utils.clip_grad_norm_, sign=1):
    def dqn_update(q_net, optimizer, batch, targets, max_grad_norm):
        all_q = q_net(getattr(batch, states))
        q = all_q.gather(1, batch.actions.unsqueeze(1)).squeeze(1) if gather else all_q.max(dim=1).values
        loss = sign * loss_fn(q, targets)
        if zero_grad:
            optimizer.zero_grad()
        loss.backward()
        if clip:
            clip_grad(q_net.parameters(), max_grad_norm)
        if zero_grad_before_step:
            optimizer.zero_grad()
        if step:
            optimizer.step()
        return loss.item() if item else loss
    return dqn_update


def test_dqn_update_accepts_huber_or_squared_error(capsys):
    check.dqn_update(dqn_cartpole.dqn_update)
    check.dqn_update(update(loss_fn=F.mse_loss))
    assert capsys.readouterr().out.count("✔ dqn_update") == 2


# the mistakes the dqn_update check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (update(zero_grad=False), "forgets optimizer.zero_grad()"),
    (update(clip=False), "does not clip the gradient norm"),
    (update(gather=False), "of the action taken"),
    (update(item=False), "loss.item()"),
    (update(step=False), "did not change"),
    (update(zero_grad=False, zero_grad_before_step=True), "call optimizer.zero_grad() before loss.backward() (not "
                                                          "between backward and step)"),
    (update(states="next_observations"), "the observations the actions were taken in"),
    (update(loss_fn=lambda q, targets: F.smooth_l1_loss(q, targets, reduction="sum")), "sums the loss"),
    (update(loss_fn=lambda q, targets: F.mse_loss(q, targets, reduction="sum")), "sums the loss"),
    (update(clip_grad=nn.utils.clip_grad_value_), "the weights after one step"),
    (update(sign=-1), "the weights after one step"),
])
def test_dqn_update_names_the_mistake(mistake, phrase):
    caught(check.dqn_update, mistake, phrase)


# ----------------------------------------------------------------- target sync
def test_hard_update_accepts_the_solution(capsys):
    check.hard_update(dqn_cartpole.hard_update)
    assert "✔ hard_update" in capsys.readouterr().out


def reversed_copy(target, source):
    source.load_state_dict(target.state_dict())


def shares_tensors(target, source):
    for t, s in zip(target.parameters(), source.parameters()):
        t.data = s.data


def returns_copy(target, source):
    return copy.deepcopy(source)


def soft(target, source):
    dqn_cartpole.soft_update(target, source, 0.5)


def rebinds(target, source):
    target = copy.deepcopy(source)  # noqa: F841  (only the local name changes; the caller's target stays as it was)


def assigns_the_tensors(target, source):
    target.load_state_dict(source.state_dict(), assign=True)


def first_layer_only(target, source):
    target.body[0].load_state_dict(source.body[0].state_dict())


# the mistakes the hard_update check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (reversed_copy, "changed the source"),
    (shares_tensors, "shares its tensors"),
    (returns_copy, "in place"),
    (soft, "differs from the source"),
    (rebinds, "differs from the source"),
    (assigns_the_tensors, "shares its tensors"),
    (first_layer_only, "differs from the source"),
])
def test_hard_update_names_the_mistake(mistake, phrase):
    caught(check.hard_update, mistake, phrase)
