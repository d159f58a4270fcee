"""Exploration noise for deterministic policies: a ~ mu(s) + noise."""

from __future__ import annotations

import numpy as np

from rl_course.lessons.ddpg import ou_step


class GaussianNoise:
    """Independent N(0, sigma^2) per action dimension (TD3's exploration, Fujimoto et al. 2018)."""

    def __init__(self, action_dim: int, sigma: float | np.ndarray, seed: int):
        self.action_dim = action_dim
        self.set_sigma(sigma)
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Nothing to forget at an episode start: each draw is independent."""

    def set_sigma(self, sigma: float) -> None:
        """The standard deviation of the draws from now on (a decayed exploration)."""
        self.sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (self.action_dim,))

    def sample(self) -> np.ndarray:
        return self.rng.normal(0.0, self.sigma)

    def state_dict(self) -> dict:
        """What a checkpoint keeps besides ``rng``: nothing, the noise has no memory."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        if state:
            raise ValueError(f"a GaussianNoise has no state to load; got {sorted(state)} (a checkpoint of OU noise?)")


class OrnsteinUhlenbeckNoise:
    """Temporally correlated noise, as in DDPG (Lillicrap et al. 2015).

    x <- x + theta (mu - x) dt + sigma sqrt(dt) N(0, 1) (:func:`ou_step`): a random walk pulled back
    to ``mu``, so consecutive actions push in the same direction (momentum for
    physical systems). The agents call ``reset()`` at each episode start, which returns x to ``mu``;
    x is part of a checkpoint (``state_dict``), so a resumed run draws the same noise.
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

    def state_dict(self) -> dict:
        """What a checkpoint keeps besides ``rng``: x, ``(action_dim,)``."""
        return {"x": self.state.copy()}

    def load_state_dict(self, state: dict) -> None:
        x = np.asarray(state.get("x"), dtype=np.float64)
        if set(state) != {"x"} or x.shape != (self.action_dim,):
            raise ValueError(f"an OrnsteinUhlenbeckNoise state is {{'x': array of shape ({self.action_dim},)}}; "
                             f"got {sorted(state)} (a checkpoint of another noise?)")
        self.state = x.copy()


