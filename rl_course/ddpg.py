"""DDPG, the lessons of notebook 04, written once (Silver et al. 2014; Lillicrap et al. 2015).

The notebook's solutions are these functions, statement for statement (a test
compares them); TD3 in notebooks 05 and 06 builds on them.

Shapes: observations ``(batch, obs_dim)``, actions ``(batch, action_dim)``,
rewards, terminated, Q-values and targets ``(batch,)``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from rl_course.agents import DDPGBaseAgent
from rl_course.buffers import ReplayBuffer
from rl_course.config import DDPGConfig
from rl_course.lessons.ddpg import actor_loss, ddpg_target
from rl_course.lessons.dqn_cartpole import soft_update
from rl_course.networks import Actor, Critic
from rl_course.noise import GaussianNoise, OrnsteinUhlenbeckNoise


class DDPGAgent(DDPGBaseAgent):
    """DDPG from the functions above: a critic step on the TD error, then an actor step up the critic."""

    def decide_agent_actions(self, observation, exploring):
        with torch.no_grad():
            action = self.actor(torch.as_tensor(observation, dtype=torch.float32).unsqueeze(0))[0].cpu().numpy()
        if exploring:
            action = action + self.noise.sample()
        return np.clip(action, self.env.action_space.low, self.env.action_space.high).astype(np.float32)

    def update_behavior_network(self):
        batch = self.replay_buffer.sample(self.batch_size, self.rng)
        targets = ddpg_target(batch, self.target_actor, self.target_critic, self.gamma)
        critic_loss = F.mse_loss(self.critic(batch.observations, batch.actions), targets)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        policy_loss = actor_loss(self.actor, self.critic, batch.observations)
        self.actor_opt.zero_grad()
        policy_loss.backward()
        self.actor_opt.step()
        return {"critic_loss": critic_loss.item(), "actor_loss": policy_loss.item()}

    def update_target_network(self):
        soft_update(self.target_actor, self.actor, self.tau)
        soft_update(self.target_critic, self.critic, self.tau)


def build_ddpg_agent(env, hyperparameters: dict | DDPGConfig, total_steps: int, seed: int, device=None,
                     metrics=None) -> DDPGAgent:
    """A ``DDPGAgent`` for a vector-observation, box-action task, configured by a registry entry's hyperparameters.

    The names are :class:`rl_course.config.DDPGConfig`'s; ``total_steps`` is the common signature's (DDPG has
    no schedule over the run).
    """
    h = DDPGConfig.from_hyperparameters(hyperparameters)
    obs_dim, action_dim = env.observation_space.shape[0], env.action_space.shape[0]
    torch.manual_seed(seed)
    actor = Actor(obs_dim, env.action_space.low, env.action_space.high, h.hidden)
    critic = Critic(obs_dim, action_dim, h.hidden)
    noise = (GaussianNoise(action_dim, h.noise_sigma, seed) if h.noise == "gaussian"
             else OrnsteinUhlenbeckNoise(action_dim, sigma=h.noise_sigma, seed=seed))
    buffer = ReplayBuffer(h.buffer_size, env.observation_space.shape, env.action_space.shape,
                          action_dtype=np.float32, device=device)
    return DDPGAgent(env, buffer, actor, critic, noise, seed, gamma=h.gamma, tau=h.tau, lr_actor=h.lr_actor,
                     lr_critic=h.lr_critic, batch_size=h.batch_size, device=device, metrics=metrics)
