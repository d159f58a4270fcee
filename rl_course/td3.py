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

from rl_course import schedules
from rl_course.buffers import ReplayBuffer
from rl_course.config import TD3Config
from rl_course.frame_buffers import FrameReplayBuffer
from rl_course.lessons.td3_carracing import TD3Agent
from rl_course.networks import PixelActor, PixelCritic
from rl_course.noise import GaussianNoise


def exploration_schedule(hyperparameters: dict | TD3Config, total_steps: int):
    """``step -> sigma`` of a decaying exploration noise over a run of ``total_steps``, or None (a constant sigma).

    The decay runs from the fraction ``noise_decay_from`` of the run to ``noise_decay_until``: late in a
    run, so that training ends on data the nearly greedy policy gathered (the policy the evaluations
    drive), or early, wide exploration first and a steadier policy afterwards.
    """
    h = TD3Config.from_hyperparameters(hyperparameters)
    if h.noise_sigma_end is None:
        return None
    return lambda step: schedules.linear(step, h.noise_decay_from * total_steps, h.noise_decay_until * total_steps,
                                         h.noise_sigma, h.noise_sigma_end)


def learning_rate_schedules(hyperparameters: dict | TD3Config, total_steps: int):
    """``{optimiser name: step -> learning rate}`` falling linearly from each rate at the warm-up's end to
    ``lr_end_fraction`` of it at ``total_steps``, or None (constant rates): late in a long run the steps
    shrink, so that what the networks learnt early is not worn away by the last data's noise."""
    h = TD3Config.from_hyperparameters(hyperparameters)
    if h.lr_end_fraction is None:
        return None
    def falling(lr):
        return lambda step: schedules.linear(step, h.warmup_steps, total_steps, lr, lr * h.lr_end_fraction)
    return {"actor_opt": falling(h.lr_actor), "critic_opt1": falling(h.lr_critic), "critic_opt2": falling(h.lr_critic)}


def build_td3_agent(env, hyperparameters: dict | TD3Config, total_steps: int, seed: int, device=None,
                    metrics=None, switches: dict | None = None) -> TD3Agent:
    """A ``TD3Agent`` for a run of ``total_steps``, configured by a registry entry's hyperparameters.

    Vector observations get MLP networks of ``hidden`` sizes; frame stacks
    ``(k, 64, 64)`` get the pixel networks (the actor on critic 1's encoder) and the frame replay buffer,
    which samples ``n_step`` transitions and shifts the sampled frames at random by up to ``shift`` pixels.
    The names are :class:`rl_course.config.TD3Config`'s; a decayed exploration noise and decayed learning
    rates follow their schedules over ``total_steps``. ``switches`` turn tricks off (``{"twin_q": False}``),
    as the ablations do.
    """
    h = TD3Config.from_hyperparameters(hyperparameters)
    observation_shape, action_space = env.observation_space.shape, env.action_space
    action_dim = action_space.shape[0]
    torch.manual_seed(seed)
    if len(observation_shape) == 3:
        stack_size = observation_shape[0]
        critics = [PixelCritic(action_dim, stack_size, h.hidden, layer_norm=h.critic_layer_norm) for _ in range(2)]
        actor = PixelActor(action_space.low, action_space.high, stack_size, h.hidden, critics[0].encoder)
        buffer = FrameReplayBuffer(h.buffer_size, observation_shape[1:], stack_size, action_space.shape,
                                   action_dtype=np.float32, device=device, n_step=h.n_step, gamma=h.gamma,
                                   shift=h.shift)
    else:
        if h.n_step != 1 or h.shift or h.critic_layer_norm:
            raise ValueError(f"n_step={h.n_step}, shift={h.shift}, critic_layer_norm={h.critic_layer_norm}: n-step "
                             "samples and random shifts are the frame buffer's, normalised critics the pixel "
                             "networks'; drop them for a task with vector observations")
        from rl_course.lessons.td3_bipedal import vector_networks  # notebook 06's lesson, for vector observations
        actor, *critics = vector_networks(observation_shape[0], action_space.low, action_space.high, h.hidden)
        buffer = ReplayBuffer(h.buffer_size, observation_shape, action_space.shape, action_dtype=np.float32,
                              device=device)
    noise = GaussianNoise(action_dim, h.noise_sigma, seed)
    return TD3Agent(env, buffer, actor, *critics, noise, seed, gamma=h.gamma, n_step=h.n_step, tau=h.tau,
                    lr_actor=h.lr_actor, lr_critic=h.lr_critic, batch_size=h.batch_size,
                    policy_delay=h.policy_delay, target_noise=h.target_noise, noise_clip=h.noise_clip,
                    saturation_penalty=h.saturation_penalty, noise_schedule=exploration_schedule(h, total_steps),
                    lr_at=learning_rate_schedules(h, total_steps), critic_weight_decay=h.critic_weight_decay,
                    device=device, metrics=metrics, **(switches or {}))
