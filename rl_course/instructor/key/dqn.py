"""Answers of notebook 02's checks: acting, the TD targets and the update step."""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import nn

from rl_course.checks.dqn import (
    acting_inputs,
    flat_parameters,
    flat_state,
    fresh_sgd,
    soft_update_inputs,
    target_inputs,
    update_inputs,
)
from rl_course.lessons import dqn_cartpole


def epsilon_greedy_action(seed: int) -> dict:
    """The greedy action on each observation, and the argmin that a reversed comparison picks."""
    q_net, observations = acting_inputs(seed)
    with torch.no_grad():
        q_values = q_net(observations).cpu()
    return {"greedy": q_values.argmax(dim=1).numpy(), "argmin": q_values.argmin(dim=1).numpy()}


CURRENT_OBSERVATIONS = ("bootstraps from the current observations s; the target looks one step ahead, at "
                        "batch.next_observations")


def masking_mistakes(batch, next_values, gamma) -> dict:
    """The targets that the classic masking and discount mistakes produce, given the next-state values."""
    r, done, cut = batch.rewards, batch.terminated, batch.truncated
    return {
        "bootstraps from terminal states: multiply the next value by (1 - terminated)": r + gamma * next_values,
        "stops bootstrapping at truncation too: a time limit is not a terminal state, mask with terminated only":
            r + gamma * (1 - torch.clamp(done + cut, max=1)) * next_values,
        "stops bootstrapping at truncation too (and 1 - terminated - truncated is -1 where both are 1): a time limit "
        "is not a terminal state, mask with terminated only": r + gamma * (1 - done - cut) * next_values,
        "the mask is reversed: bootstrap where the episode continues, (1 - terminated), not where it ended":
            r + gamma * done * next_values,
        "drops the discount gamma": r + (1 - done) * next_values,
        "masks with truncated instead of terminated: only termination ends the bootstrap":
            r + gamma * (1 - cut) * next_values,
    }


def _as_arrays(expected, mistakes: dict) -> dict:
    return {"expected": expected.numpy(), "mistakes": {message: wrong.numpy() for message, wrong in mistakes.items()}}


def td_target(seed: int, size: int) -> dict:
    batch, target_q_net, gamma = target_inputs(seed, size, double=False)
    with torch.no_grad():
        next_q, current_q = target_q_net(batch.next_observations), target_q_net(batch.observations)
    mistakes = masking_mistakes(batch, next_q.max(dim=1).values, gamma)
    future = lambda values: batch.rewards + gamma * (1 - batch.terminated) * values
    mistakes["uses the mean over next actions; DQN takes the max"] = future(next_q.mean(dim=1))
    mistakes["uses the min over next actions; DQN takes the max"] = future(next_q.min(dim=1).values)
    mistakes["adds the indices of the best actions; .max(dim=1) returns (values, indices), take .values"] = future(
        next_q.max(dim=1).indices)
    mistakes[CURRENT_OBSERVATIONS] = future(current_q.max(dim=1).values)
    return _as_arrays(dqn_cartpole.td_target(batch, target_q_net, gamma), mistakes)


def double_dqn_target(seed: int, size: int) -> dict:
    batch, q_net, target_q_net, gamma = target_inputs(seed, size, double=True)
    with torch.no_grad():
        online, target = q_net(batch.next_observations), target_q_net(batch.next_observations)
        online_now, target_now = q_net(batch.observations), target_q_net(batch.observations)
    chosen = target.gather(1, online.argmax(dim=1, keepdim=True)).squeeze(1)
    mistakes = masking_mistakes(batch, chosen, gamma)
    future = lambda values: batch.rewards + gamma * (1 - batch.terminated) * values
    mistakes.update({
        "this is the plain DQN target (max of the target network); let the online network choose a'":
            future(target.max(dim=1).values),
        "the online network both chooses and values a'; value it with the target network":
            future(online.max(dim=1).values),
        "the networks are swapped: the online network chooses a', the target network values it":
            future(online.gather(1, target.argmax(dim=1, keepdim=True)).squeeze(1)),
        CURRENT_OBSERVATIONS: future(target_now.gather(1, online_now.argmax(dim=1, keepdim=True)).squeeze(1)),
    })
    return _as_arrays(dqn_cartpole.double_dqn_target(batch, q_net, target_q_net, gamma), mistakes)


def _one_step(q_net, batch, targets, max_grad_norm, *, loss_fn=F.smooth_l1_loss, zero_grad=True, clip=True,
              gather=True, states="observations"):
    """The parameters after one SGD step of a (possibly mistaken) update, on copies, and its loss."""
    q_net = copy.deepcopy(q_net)
    optimizer = fresh_sgd(q_net)
    if zero_grad:
        optimizer.zero_grad()
    all_q = q_net(getattr(batch, states))
    q = all_q.gather(1, batch.actions.unsqueeze(1)).squeeze(1) if gather else all_q.max(dim=1).values
    loss = loss_fn(q, targets)
    loss.backward()
    if clip:
        nn.utils.clip_grad_norm_(q_net.parameters(), max_grad_norm)
    optimizer.step()
    return flat_parameters(q_net), loss.item()


def dqn_update(seed: int) -> dict:
    """The weights and loss after one step with the Huber loss, and with the squared error (also accepted)."""
    q_net, batch, targets, max_grad_norm = update_inputs(seed)
    huber, huber_loss = _one_step(q_net, batch, targets, max_grad_norm)
    mse, mse_loss = _one_step(q_net, batch, targets, max_grad_norm, loss_fn=F.mse_loss)
    with torch.no_grad():  # the losses a sum instead of the mean returns (its step is the same: clipping rescales it)
        q = q_net(batch.observations).gather(1, batch.actions.unsqueeze(1)).squeeze(1)
        sums = {f"{name}_sum": loss_fn(q, targets, reduction="sum").item()
                for name, loss_fn in (("huber", F.smooth_l1_loss), ("mse", F.mse_loss))}
    return {"huber": huber, "huber_loss": huber_loss, "mse": mse, "mse_loss": mse_loss, **sums, "mistakes": {
        "forgets optimizer.zero_grad(): gradients of earlier steps are added to this one":
            _one_step(q_net, batch, targets, max_grad_norm, zero_grad=False)[0],
        "does not clip the gradient norm: call nn.utils.clip_grad_norm_(q_net.parameters(), max_grad_norm) "
        "between backward() and step()": _one_step(q_net, batch, targets, max_grad_norm, clip=False)[0],
        "fits max_a Q(s, a); the loss is on Q(s, a) of the action taken: q_net(obs).gather(1, actions.unsqueeze(1))":
            _one_step(q_net, batch, targets, max_grad_norm, gather=False)[0],
        "fits Q(s', a), on the next observations; the loss is on the observations the actions were taken in":
            _one_step(q_net, batch, targets, max_grad_norm, states="next_observations")[0],
    }}


def soft_update(seed: int) -> dict:
    target, source, tau = soft_update_inputs(seed)
    t0, s0 = flat_state(target.state_dict()), flat_state(source.state_dict())
    return {"expected": tau * s0 + (1 - tau) * t0, "mistakes": {
        "applies tau the wrong way round: the target keeps 1 - tau of itself and takes tau of the source":
            (1 - tau) * s0 + tau * t0,
        "copies the source (a hard update); a soft update moves only a fraction tau": s0,
    }}
