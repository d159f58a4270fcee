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

from rl_course import schedules
from rl_course.agents import DQNBaseAgent, hard_update, soft_update
from rl_course.buffers import Batch, FrameReplayBuffer, ReplayBuffer
from rl_course.config import DQNConfig
from rl_course.networks import NatureCNN, QNetwork
from rl_course.tabular import linear_epsilon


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


class DQNAgent(DQNBaseAgent):
    """DQN (or Double DQN with ``double=True``) from the functions above."""

    double = False

    def decide_agent_actions(self, observation, exploring):
        epsilon = self.epsilon_at(self.total_time_step) if exploring else 0.0
        return epsilon_greedy_action(self.q_net, observation, epsilon, self.rng)

    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        if self.double:
            targets = double_dqn_target(batch, self.q_net, self.target_q_net, self.bootstrap_discount)
        else:
            targets = td_target(batch, self.target_q_net, self.bootstrap_discount)
        return {"loss": dqn_update(self.q_net, self.optimizer, batch, targets, self.max_grad_norm)}

    def update_target_network(self):
        if self.tau is not None:  # Polyak averaging: the target trails the online network smoothly
            soft_update(self.target_q_net, self.q_net, self.tau)
        elif self.total_time_step % self.target_update_every == 0:
            hard_update(self.target_q_net, self.q_net)


def build_dqn_agent(env, hyperparameters: dict | DQNConfig, total_steps: int, seed: int, device=None,
                    metrics=None) -> DQNAgent:
    """A ``DQNAgent`` for a run of ``total_steps``, configured by a registry entry's hyperparameters.

    Vector observations get a ``QNetwork`` of ``hidden`` sizes and a ``ReplayBuffer``;
    frame stacks ``(k, 84, 84)`` get the Nature CNN and the ``FrameReplayBuffer``, which with
    ``n_step`` > 1 sums that many rewards per sampled transition. The names are
    :class:`rl_course.config.DQNConfig`'s; ε and the learning rate follow their schedules over ``total_steps``.
    """
    h = DQNConfig.from_hyperparameters(hyperparameters)
    observation_shape, n_actions = env.observation_space.shape, env.action_space.n
    torch.manual_seed(seed)
    if len(observation_shape) == 3:
        q_net = NatureCNN(n_actions, stack_size=observation_shape[0])
        buffer = FrameReplayBuffer(h.buffer_size, observation_shape[1:], observation_shape[0], device=device,
                                   n_step=h.n_step, gamma=h.gamma)
    elif h.n_step != 1:
        raise ValueError(f"n_step={h.n_step}: n-step returns are sampled by the frame buffer only; "
                         "drop n_step for a task with vector observations")
    else:
        q_net = QNetwork(observation_shape[0], n_actions, h.hidden)
        buffer = ReplayBuffer(h.buffer_size, observation_shape, device=device)
    target = {"tau": h.tau} if h.tau is not None else {"target_update_every": h.target_update_every}
    lr_at = None
    if h.lr_end is not None:  # linearly over the whole run
        lr_at = lambda step: schedules.linear(step, 0, total_steps, h.lr, h.lr_end)
    agent = DQNAgent(env, buffer, q_net, seed, gamma=h.gamma, n_step=h.n_step, lr=h.lr, lr_at=lr_at,
                     batch_size=h.batch_size, max_grad_norm=h.max_grad_norm, adam_eps=h.adam_eps,
                     device=device, metrics=metrics, **target,
                     epsilon_at=lambda step: linear_epsilon(step, total_steps, h.epsilon_start, h.epsilon_end,
                                                            h.decay_fraction))
    agent.double = h.double
    return agent
