"""DQN, the lessons of notebook 02, written once (Mnih et al. 2013, 2015; van Hasselt et al. 2016).

The notebook's solutions are these functions, statement for statement (a test
compares them); notebook 03 and the benchmarks use them from here.

Shapes: observations ``(batch, *obs_shape)``, Q-values ``(batch, n_actions)``,
rewards, terminated and targets ``(batch,)``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rl_course.agents import DQNBaseAgent
from rl_course.buffers import Batch


def epsilon_greedy_action(q_net: nn.Module, observation: np.ndarray, epsilon: float,
                          rng: np.random.Generator) -> int:
    """With probability ``epsilon`` a uniformly random action, else argmax_a Q(observation, a).

    ``observation``: one observation ``obs_shape`` (no batch dimension).
    """
    if rng.random() < epsilon:
        return int(rng.integers(q_net.n_actions))
    with torch.no_grad():
        q_values = q_net(torch.as_tensor(observation).unsqueeze(0))
    return int(q_values.argmax(dim=1).item())


def td_target(rewards, next_observations, terminated, target_q_net, gamma) -> torch.Tensor:
    """y = r + gamma * (1 - terminated) * max_a' Q_target(s', a'), without gradient.

    Only termination stops the bootstrap: a transition cut by the time limit
    (truncated) still has a future, so its target keeps the next state's value.
    """
    with torch.no_grad():
        next_q = target_q_net(next_observations).max(dim=1).values
    return rewards + gamma * (1 - terminated) * next_q


def double_dqn_target(rewards, next_observations, terminated, q_net, target_q_net, gamma) -> torch.Tensor:
    """Double DQN: the online network picks a', the target network values it (van Hasselt et al. 2016)."""
    with torch.no_grad():
        best_actions = q_net(next_observations).argmax(dim=1, keepdim=True)
        next_q = target_q_net(next_observations).gather(1, best_actions).squeeze(1)
    return rewards + gamma * (1 - terminated) * next_q


def dqn_update(q_net, optimizer, batch: Batch, targets, max_grad_norm) -> float:
    """One gradient step on the Huber loss between Q(s, a) and the targets; returns the loss."""
    q_values = q_net(batch.observations).gather(1, batch.actions.unsqueeze(1)).squeeze(1)
    loss = F.smooth_l1_loss(q_values, targets)
    optimizer.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(q_net.parameters(), max_grad_norm)
    optimizer.step()
    return loss.item()


class DQNAgent(DQNBaseAgent):
    """DQN (or Double DQN with ``double=True``) from the functions above."""

    double = False

    def decide_agent_actions(self, observation, exploring):
        epsilon = self.epsilon_at(self.total_time_step) if exploring else 0.0
        return epsilon_greedy_action(self.q_net, observation, epsilon, self.rng)

    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        if self.double:
            targets = double_dqn_target(batch.rewards, batch.next_observations, batch.terminated, self.q_net,
                                        self.target_q_net, self.gamma)
        else:
            targets = td_target(batch.rewards, batch.next_observations, batch.terminated, self.target_q_net, self.gamma)
        return {"loss": dqn_update(self.q_net, self.optimizer, batch, targets, self.max_grad_norm)}
