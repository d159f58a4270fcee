"""One seed for every random thing in a notebook."""

from __future__ import annotations

import random
from contextlib import contextmanager

import numpy as np
import torch


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python's ``random``, NumPy's global RNG and torch (CPU and CUDA).

    Returns a fresh ``numpy.random.Generator`` seeded with ``seed``: pass it
    (or ``seed`` itself) to whatever needs its own stream. Environments are
    seeded separately, through ``env.reset(seed=...)`` (each episode its own seed in this course)
    and ``env.action_space.seed(...)``, which the agents do themselves.
    """
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)  # also seeds every CUDA device
    return np.random.default_rng(seed)


@contextmanager
def drawing_from(generator: torch.Generator):
    """Inside the block, torch's draws on the CPU (a network's initialisation, a distribution's samples) come
    from ``generator``, which goes on from where the block left it; torch's global stream is left as it was.

    An agent that owns its stream so draws the same whatever else the notebook drew before, and changes
    nothing for the cells after it (``torch.distributions`` take no generator of their own).
    """
    with torch.random.fork_rng(devices=[]):
        torch.set_rng_state(generator.get_state())
        try:
            yield
        finally:
            generator.set_state(torch.get_rng_state())
