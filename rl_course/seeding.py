"""One seed for every random thing in a notebook."""

from __future__ import annotations

import random

import gymnasium as gym
import numpy as np
import torch


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python's ``random``, NumPy's global RNG and torch (CPU and CUDA).

    Returns a fresh ``numpy.random.Generator`` seeded with ``seed``: pass it
    (or ``seed`` itself) to whatever needs its own stream. Environments are
    seeded separately, with :func:`seed_env`, because gymnasium seeds an
    environment through its first ``reset``.
    """
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)  # also seeds every CUDA device
    return np.random.default_rng(seed)


def seed_env(env: gym.Env, seed: int):
    """Reset ``env`` with ``seed`` and seed its action space; return ``reset``'s result.

    Seeding the action space matters: ``env.action_space.sample()`` has its
    own RNG, and an unseeded one makes "random" exploration unrepeatable.
    """
    env.action_space.seed(seed)
    return env.reset(seed=seed)
