"""Exploration noise for deterministic policies: a ~ mu(s) + noise."""

from __future__ import annotations

import numpy as np


class GaussianNoise:
    """Independent N(0, sigma^2) per action dimension (TD3's exploration, Fujimoto et al. 2018)."""

    def __init__(self, action_dim: int, sigma: float | np.ndarray, seed: int):
        self.action_dim, self.sigma = action_dim, np.broadcast_to(np.asarray(sigma, dtype=np.float64), (action_dim,))
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Nothing to forget: each draw is independent (kept so both noises share one interface)."""

    def sample(self) -> np.ndarray:
        return self.rng.normal(0.0, self.sigma)


class OrnsteinUhlenbeckNoise:
    """Temporally correlated noise, as in DDPG (Lillicrap et al. 2015).

    x <- x + theta (mu - x) dt + sigma sqrt(dt) N(0, 1) (:func:`ou_step`): a random walk pulled back
    to ``mu``, so consecutive actions push in the same direction (momentum for
    physical systems). ``reset()`` at each episode start returns x to ``mu``.
    """

    def __init__(self, action_dim: int, sigma: float = 0.2, theta: float = 0.15, dt: float = 1e-2,
                 mu: float = 0.0, seed: int = 0):
        self.action_dim, self.sigma, self.theta, self.dt, self.mu = action_dim, sigma, theta, dt, mu
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        self.state = np.full(self.action_dim, self.mu, dtype=np.float64)

    def sample(self) -> np.ndarray:
        self.state = ou_step(self.state, self.theta, self.mu, self.sigma, self.dt, self.rng)
        return self.state.copy()


def ou_step(state: np.ndarray, theta: float, mu: float, sigma: float, dt: float,
            rng: np.random.Generator) -> np.ndarray:
    """One Ornstein-Uhlenbeck step: pulled back towards mu, pushed by Gaussian noise scaled by sqrt(dt)."""
    return state + theta * (mu - state) * dt + sigma * np.sqrt(dt) * rng.normal(size=state.shape)
