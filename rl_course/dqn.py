"""DQN, the lessons of notebook 02, written once (Mnih et al. 2013, 2015; van Hasselt et al. 2016).

The notebook's solutions are these functions, statement for statement (a test
compares them); notebook 03 and the benchmarks use them from here.

Shapes: observations ``(batch, *obs_shape)``, Q-values ``(batch, n_actions)``,
rewards, terminated and targets ``(batch,)``.
"""

from __future__ import annotations

import torch

from rl_course import schedules
from rl_course.agents import DQNBaseAgent
from rl_course.buffers import ReplayBuffer
from rl_course.config import DQNConfig
from rl_course.frame_buffers import FrameReplayBuffer
from rl_course.lessons.dqn_cartpole import (
    double_dqn_target,
    dqn_update,
    epsilon_greedy_action,
    hard_update,
    soft_update,
    td_target,
)
from rl_course.lessons.dqn_pong import NatureCNN
from rl_course.lessons.qlearning import linear_epsilon
from rl_course.networks import QNetwork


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
