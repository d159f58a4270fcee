"""The lessons of notebook 02, DQN on CartPole (Mnih et al. 2013, 2015; van Hasselt et al. 2016).

The functions its TODO cells define, and nothing else; the notebook's solutions are these, statement
for statement (a test compares them). Shapes: observations ``(batch, *obs_shape)``, Q-values
``(batch, n_actions)``, rewards, terminated and targets ``(batch,)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

if TYPE_CHECKING:
    from rl_course.buffers import Batch


def epsilon_greedy_action(q_net: nn.Module, observation: np.ndarray, epsilon: float,
                          rng: np.random.Generator) -> int:
    """With probability ``epsilon`` a uniformly random action, else argmax_a Q(observation, a).

    ``observation``: one observation ``obs_shape`` (no batch dimension), a tensor on the Q-network's device,
    as the agent hands it over.
    """
    if rng.random() < epsilon:
        return int(rng.integers(q_net.n_actions))
    with torch.no_grad():
        q_values = q_net(torch.as_tensor(observation).unsqueeze(0))
    return int(q_values.argmax(dim=1).item())


def td_target(batch: Batch, target_q_net: nn.Module, gamma: float) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * max_a' Q_target(s', a'), without gradient: ``(batch,)``.

    Only termination stops the bootstrap: a transition cut by the time limit
    (``batch.truncated``) still has a future, so its target keeps the next state's value.
    """
    with torch.no_grad():
        next_q = target_q_net(batch.next_observations).max(dim=1).values
    return batch.rewards + gamma * (1 - batch.terminated) * next_q


def double_dqn_target(batch: Batch, q_net: nn.Module, target_q_net: nn.Module, gamma: float) -> torch.Tensor:
    """Double DQN: the online network picks a', the target network values it (van Hasselt et al. 2016)."""
    with torch.no_grad():
        best_actions = q_net(batch.next_observations).argmax(dim=1, keepdim=True)
        next_q = target_q_net(batch.next_observations).gather(1, best_actions).squeeze(1)
    return batch.rewards + gamma * (1 - batch.terminated) * next_q


def dqn_update(q_net, optimizer, batch: Batch, targets, max_grad_norm) -> float:
    """One gradient step on the Huber loss between Q(s, a) and the targets; returns the loss."""
    q_values = q_net(batch.observations).gather(1, batch.actions.unsqueeze(1)).squeeze(1)
    loss = F.smooth_l1_loss(q_values, targets)
    optimizer.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(q_net.parameters(), max_grad_norm)
    optimizer.step()
    return loss.item()


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging, in place: target <- tau * source + (1 - tau) * target."""
    with torch.no_grad():
        for target_parameter, parameter in zip(target.parameters(), source.parameters()):
            target_parameter.lerp_(parameter, tau)


def hard_update(target: nn.Module, source: nn.Module) -> None:
    """Copy ``source``'s weights into ``target`` (DQN's periodic target sync)."""
    target.load_state_dict(source.state_dict())
