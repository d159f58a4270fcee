"""The lessons of notebook 05, TD3 on CarRacing (Fujimoto et al. 2018): the definitions its TODO cells
make, and nothing else; statement for statement the notebook's solutions (a test compares them).

Three changes to DDPG: clipped double-Q (the target takes the smaller of two target critics), target
policy smoothing (the target action plus clipped noise), delayed policy updates (the actor and the
targets move every ``policy_delay`` critic steps). Shapes: observations ``(batch, *obs_shape)``,
actions ``(batch, action_dim)``, rewards, terminated, Q-values and targets ``(batch,)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rl_course.agents import TD3BaseAgent
from rl_course.lessons.ddpg import actor_loss
from rl_course.networks import tanh_saturation

if TYPE_CHECKING:
    from rl_course.buffers import Batch


def smoothed_target_action(target_actor: nn.Module, next_observations: torch.Tensor, target_noise: float,
                           noise_clip: float) -> torch.Tensor:
    """mu'(s') + clip(N(0, target_noise^2), -noise_clip, noise_clip), clipped to the action bounds."""
    action = target_actor(next_observations)
    noise = (torch.randn_like(action) * target_noise).clamp(-noise_clip, noise_clip)
    return torch.max(torch.min(action + noise, target_actor.action_high), target_actor.action_low)


def clipped_double_q_target(batch: Batch, target_critic1: nn.Module, target_critic2: nn.Module,
                            next_actions: torch.Tensor, gamma: float) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * min(Q1'(s', a'), Q2'(s', a')), without gradient."""
    with torch.no_grad():
        next_q = torch.min(target_critic1(batch.next_observations, next_actions),
                           target_critic2(batch.next_observations, next_actions))
    return batch.rewards + gamma * (1 - batch.terminated) * next_q


def exploration_action(actor: nn.Module, observation: np.ndarray, noise, low: np.ndarray,
                       high: np.ndarray) -> np.ndarray:
    """mu(s) plus exploration noise, clipped to [low, high]: ``obs_shape`` -> ``(action_dim,)`` float32."""
    with torch.no_grad():
        action = actor(torch.as_tensor(observation).unsqueeze(0))[0].cpu().numpy()
    return np.clip(action + noise.sample(), low, high).astype(np.float32)


def critic_step(critic: nn.Module, optimizer: torch.optim.Optimizer, batch: Batch, targets: torch.Tensor) -> float:
    """One gradient step on the squared TD error of one critic; returns the loss."""
    loss = F.mse_loss(critic(batch.observations, batch.actions), targets)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return loss.item()


class TD3Agent(TD3BaseAgent):
    """TD3 from the functions above; the constructor's switches turn each trick off for the ablations.

    ``twin_q=False``: the target uses critic 1 alone (DDPG's overestimating target).
    ``target_smoothing=False``: the target action is mu'(s') without noise.
    ``policy_delay=1``: no policy delay.
    """

    def decide_agent_actions(self, observation, exploring):
        if not exploring:
            with torch.no_grad():
                return self.actor_net(torch.as_tensor(observation).unsqueeze(0))[0].cpu().numpy()
        return exploration_action(self.actor_net, observation, self.noise, self.env.action_space.low,
                                  self.env.action_space.high)

    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        with torch.no_grad():
            if self.target_smoothing:
                next_actions = smoothed_target_action(self.target_actor_net, batch.next_observations,
                                                      self.target_noise, self.noise_clip)
            else:
                next_actions = self.target_actor_net(batch.next_observations)
        second = self.target_critic_net2 if self.twin_q else self.target_critic_net1
        targets = clipped_double_q_target(batch, self.target_critic_net1, second, next_actions,
                                          self.bootstrap_discount)
        losses = {"critic_loss1": critic_step(self.critic_net1, self.critic_opt1, batch, targets)}
        if self.twin_q:
            losses["critic_loss2"] = critic_step(self.critic_net2, self.critic_opt2, batch, targets)
        if self.total_time_step % self.policy_delay == 0:  # the delayed policy update
            loss = (actor_loss(self.actor_net, self.critic_net1, batch.observations)
                    + self.saturation_penalty * tanh_saturation(self.actor_net, batch.observations))
            self.actor_opt.zero_grad()
            loss.backward()
            self.actor_opt.step()
            losses["actor_loss"] = loss.item()
        return losses


class GrassPenalty(gym.Wrapper):
    """CarRacing: each frame with all four wheels on the grass costs `penalty` more; after `patience` such
    frames in a row the episode is cut short (truncated: the car could still drive back). Notebook 05's solution."""

    def __init__(self, env, penalty=0.05, patience=100):
        super().__init__(env)
        self.penalty, self.patience = penalty, patience
        self.frames_on_grass = 0

    def reset(self, **kwargs):
        self.frames_on_grass = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        on_grass = all(len(wheel.tiles) == 0 for wheel in self.env.unwrapped.car.wheels)
        self.frames_on_grass = self.frames_on_grass + 1 if on_grass else 0
        if on_grass:
            reward -= self.penalty
        return observation, reward, terminated, truncated or self.frames_on_grass >= self.patience, info
