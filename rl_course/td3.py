"""TD3, the lessons of notebook 05, written once (Fujimoto et al. 2018).

Three changes to DDPG, each against the critic's overestimation:

- clipped double-Q: the target takes the *smaller* of two target critics;
- target policy smoothing: the target action is the target actor's plus
  clipped Gaussian noise, so the critic cannot exploit a sharp peak of Q;
- delayed policy updates: the actor and the targets move every ``policy_delay``
  critic steps, once the critics have caught up.

The notebook's solutions are these functions, statement for statement (a test
compares them); notebook 06 uses them from here.

Shapes: observations ``(batch, *obs_shape)``, actions ``(batch, action_dim)``,
rewards, terminated, Q-values and targets ``(batch,)``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rl_course import schedules
from rl_course.agents import TD3BaseAgent
from rl_course.buffers import Batch, FrameReplayBuffer, ReplayBuffer
from rl_course.config import TD3Config
from rl_course.ddpg import actor_loss
from rl_course.networks import Actor, Critic, PixelActor, PixelCritic
from rl_course.noise import GaussianNoise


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


def tanh_saturation(actor: nn.Module, observations: torch.Tensor) -> torch.Tensor:
    """mean(raw^2) of the actor's outputs before tanh, a scalar: small while the actor stays off tanh's flat ends.

    Added to the actor's loss with a small weight, it keeps the actions where
    the critic's gradient still reaches the actor: once tanh saturates, the
    actor stops hearing dQ/da and keeps its corner of the action box even where
    the critic has learnt better (the action penalty of Andrychowicz et al.'s
    HER, on the raw outputs).
    """
    return actor.raw(observations).pow(2).mean()


def vector_networks(obs_dim, action_low, action_high, hidden):
    """TD3's actor and twin critics for vector observations, each an MLP of ``hidden`` sizes (400, 300 in the paper).

    The critics are two separately initialised networks: the min of two
    independent estimates is what damps overestimation.
    """
    actor = Actor(obs_dim, action_low, action_high, hidden)
    critic1 = Critic(obs_dim, len(action_low), hidden)
    critic2 = Critic(obs_dim, len(action_low), hidden)
    return actor, critic1, critic2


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
        targets = clipped_double_q_target(batch, self.target_critic_net1, second, next_actions, self.gamma)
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


def exploration_schedule(hyperparameters: dict | TD3Config, total_steps: int):
    """``step -> sigma`` of a decaying exploration noise over a run of ``total_steps``, or None (a constant sigma).

    The decay starts at the fraction ``noise_decay_from`` of the run, so that training ends on data the
    nearly greedy policy gathered: the policy the evaluations drive.
    """
    h = TD3Config.from_hyperparameters(hyperparameters)
    if h.noise_sigma_end is None:
        return None
    return lambda step: schedules.linear(step, h.noise_decay_from * total_steps, total_steps,
                                         h.noise_sigma, h.noise_sigma_end)


def build_td3_agent(env, hyperparameters: dict | TD3Config, total_steps: int, seed: int, device=None,
                    metrics=None, switches: dict | None = None) -> TD3Agent:
    """A ``TD3Agent`` for a run of ``total_steps``, configured by a registry entry's hyperparameters.

    Vector observations get MLP networks of ``hidden`` sizes; frame stacks
    ``(k, 64, 64)`` get the pixel networks (the actor on critic 1's encoder) and the frame replay buffer.
    The names are :class:`rl_course.config.TD3Config`'s; a decayed exploration noise follows its
    schedule over ``total_steps``. ``switches`` turn tricks off (``{"twin_q": False}``), as the ablations do.
    """
    h = TD3Config.from_hyperparameters(hyperparameters)
    observation_shape, action_space = env.observation_space.shape, env.action_space
    action_dim = action_space.shape[0]
    torch.manual_seed(seed)
    if len(observation_shape) == 3:
        stack_size = observation_shape[0]
        critics = [PixelCritic(action_dim, stack_size, h.hidden) for _ in range(2)]
        actor = PixelActor(action_space.low, action_space.high, stack_size, h.hidden, critics[0].encoder)
        buffer = FrameReplayBuffer(h.buffer_size, observation_shape[1:], stack_size, action_space.shape,
                                   action_dtype=np.float32, device=device)
    else:
        actor, *critics = vector_networks(observation_shape[0], action_space.low, action_space.high, h.hidden)
        buffer = ReplayBuffer(h.buffer_size, observation_shape, action_space.shape, action_dtype=np.float32,
                              device=device)
    noise = GaussianNoise(action_dim, h.noise_sigma, seed)
    return TD3Agent(env, buffer, actor, *critics, noise, seed, gamma=h.gamma, tau=h.tau,
                    lr_actor=h.lr_actor, lr_critic=h.lr_critic, batch_size=h.batch_size,
                    policy_delay=h.policy_delay, target_noise=h.target_noise, noise_clip=h.noise_clip,
                    saturation_penalty=h.saturation_penalty, noise_schedule=exploration_schedule(h, total_steps),
                    device=device, metrics=metrics, **(switches or {}))
