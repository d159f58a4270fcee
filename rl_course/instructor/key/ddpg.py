"""Answers of notebook 04's checks: squashing, the critic's input, the DDPG target, the actor loss,
the soft update and the Ornstein-Uhlenbeck step."""

from __future__ import annotations

import numpy as np
import torch

from rl_course.checks.ddpg import (
    OU_INPUTS,
    actor_loss_inputs,
    critic_inputs,
    squash_edge_inputs,
    squash_inputs,
    target_inputs,
)
from rl_course.instructor.key.dqn import CURRENT_OBSERVATIONS, masking_mistakes
from rl_course.lessons import ddpg


def squash_to_bounds(seed: int) -> dict:
    raw, low, high = squash_inputs(seed)
    with torch.no_grad():
        return {"expected": ddpg.squash_to_bounds(raw, low, high).numpy(),
                "tanh_times_high": (torch.tanh(raw) * high).numpy(), "clamped": torch.clamp(raw, low, high).numpy(),
                "sigmoid": (low + torch.sigmoid(raw) * (high - low)).numpy(),
                "twice": ddpg.squash_to_bounds(torch.tanh(raw), low, high).numpy()}


def squash_to_bounds_edge_cases(seed: int) -> list:
    with torch.no_grad():
        return [ddpg.squash_to_bounds(raw, low, high).numpy() for raw, low, high in squash_edge_inputs(seed)]


def critic_value(seed: int) -> dict:
    body, observations, actions = critic_inputs(seed)
    with torch.no_grad():
        return {"expected": ddpg.critic_value(body, observations, actions).numpy(), "mistakes": {
            "puts the action before the state; the body was built for [state, action] rows":
                body(torch.cat([actions, observations], dim=1)).squeeze(1).numpy()}}


def ddpg_target(seed: int) -> dict:
    batch, target_actor, target_critic, gamma = target_inputs(seed)
    with torch.no_grad():
        next_q = target_critic(batch.next_observations, target_actor(batch.next_observations))
        stored = target_critic(batch.next_observations, batch.actions)
        current = target_critic(batch.observations, target_actor(batch.observations))
    mistakes = {message: wrong.numpy() for message, wrong in masking_mistakes(batch, next_q, gamma).items()}
    mistakes["uses the stored action a; the target values the target actor's action mu'(s') in s'"] = (
        batch.rewards + gamma * (1 - batch.terminated) * stored).numpy()
    mistakes[CURRENT_OBSERVATIONS] = (batch.rewards + gamma * (1 - batch.terminated) * current).numpy()
    return {"expected": ddpg.ddpg_target(batch, target_actor, target_critic, gamma).numpy(), "mistakes": mistakes}


def actor_loss(seed: int) -> dict:
    actor, critic, observations = actor_loss_inputs(seed)
    with torch.no_grad():
        q = critic(observations, actor(observations))
    return {"expected": ddpg.actor_loss(actor, critic, observations).item(), "mistakes": {
        "has the wrong sign: the actor climbs the critic, so minimise -Q(s, mu(s))": q.mean().item(),
        "sums over the batch; take the mean, so the step size does not grow with the batch": -q.sum().item(),
    }}


def ou_step(seed: int) -> dict:
    state, theta, mu, sigma, dt = OU_INPUTS
    draw = np.random.default_rng(seed).normal(size=state.shape)
    drift = theta * (mu - state) * dt
    return {"expected": ddpg.ou_step(state, theta, mu, sigma, dt, np.random.default_rng(seed)), "mistakes": {
        "does not scale the noise by sqrt(dt)": state + drift + sigma * draw,
        "scales the noise by dt; Brownian increments grow with sqrt(dt)": state + drift + sigma * dt * draw,
        "the drift pushes away from mu; it is theta (mu - x) dt": state - drift + sigma * np.sqrt(dt) * draw,
        "forgets the drift, so the noise is a random walk that wanders off": state + sigma * np.sqrt(dt) * draw,
        "does not scale the drift by dt; it is theta (mu - x) dt":
            state + theta * (mu - state) + sigma * np.sqrt(dt) * draw,
        "draws one normal number for all dimensions; draw one per dimension, rng.normal(size=state.shape)":
            state + drift + sigma * np.sqrt(dt) * np.random.default_rng(seed).normal(),
    }}
