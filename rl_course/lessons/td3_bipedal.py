"""The lessons of notebook 06, TD3 on BipedalWalker: the definitions its TODO cells make, and nothing else;
statement for statement the notebook's solutions (a test compares them)."""

from __future__ import annotations

import gymnasium as gym

from rl_course.networks import Actor, Critic


def vector_networks(obs_dim, action_low, action_high, hidden):
    """TD3's actor and twin critics for vector observations, each an MLP of ``hidden`` sizes (400, 300 in the paper).

    The critics are two separately initialised networks: the min of two
    independent estimates is what damps overestimation.
    """
    actor = Actor(obs_dim, action_low, action_high, hidden)
    critic1 = Critic(obs_dim, len(action_low), hidden)
    critic2 = Critic(obs_dim, len(action_low), hidden)
    return actor, critic1, critic2


class FallPenalty(gym.Wrapper):
    """BipedalWalker's -100 for falling becomes `penalty`; every other reward is kept.

    The walker's episode also terminates when it reaches the far end, with an
    ordinary reward: only the fall, a terminating step whose reward is exactly
    -100, changes. Notebook 06's solution, statement for statement.
    """

    def __init__(self, env, penalty):
        super().__init__(env)
        self.penalty = penalty

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        fell = terminated and reward == -100.0
        return observation, self.penalty if fell else reward, terminated, truncated, info
