"""The lessons of notebook 04, DDPG (Silver et al. 2014; Lillicrap et al. 2015): the functions its TODO
cells define, and nothing else; statement for statement the notebook's solutions (a test compares them).

Shapes: observations ``(batch, obs_dim)``, actions ``(batch, action_dim)``, rewards, terminated,
Q-values and targets ``(batch,)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

if TYPE_CHECKING:
    from rl_course.buffers import Batch


def squash_to_bounds(raw: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """tanh squashes the actor's raw output to [-1, 1]; an affine map then fits it onto [low, high]."""
    return low + (torch.tanh(raw) + 1) * (high - low) / 2


def critic_value(critic_body: nn.Module, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Q(s, a): the state and the action enter together, as one row ``(batch, obs_dim + action_dim)``."""
    return critic_body(torch.cat([observations, actions], dim=1)).squeeze(1)


def ddpg_target(batch: Batch, target_actor: nn.Module, target_critic: nn.Module, gamma: float) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * Q'(s', mu'(s')), through the *target* actor and critic, without gradient."""
    with torch.no_grad():
        next_q = target_critic(batch.next_observations, target_actor(batch.next_observations))
    return batch.rewards + gamma * (1 - batch.terminated) * next_q


def actor_loss(actor: nn.Module, critic: nn.Module, observations: torch.Tensor) -> torch.Tensor:
    """The deterministic policy gradient as a loss: minimise -Q(s, mu(s)), i.e. climb the critic."""
    return -critic(observations, actor(observations)).mean()


def deterministic_policy(actor):
    """The policy to evaluate: ``observation -> actor's action`` as a NumPy array, no noise, no gradient.

    The actor may be on a GPU (the agents' device): the observation, a NumPy array, goes to its parameters'
    device, and the action comes back to the CPU.
    """
    device = next(actor.parameters()).device  # the observations come as arrays, the actor may be on a GPU

    def policy(observation):
        with torch.no_grad():
            return actor(torch.as_tensor(observation, device=device).unsqueeze(0))[0].cpu().numpy()
    return policy


def ou_step(state: np.ndarray, theta: float, mu: float, sigma: float, dt: float,
            rng: np.random.Generator) -> np.ndarray:
    """One Ornstein-Uhlenbeck step: pulled back towards mu, pushed by Gaussian noise scaled by sqrt(dt)."""
    return state + theta * (mu - state) * dt + sigma * np.sqrt(dt) * rng.normal(size=state.shape)
