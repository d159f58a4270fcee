"""The distributions a stochastic policy draws its actions from, as PPO uses them.

A policy's distribution here does three things: it *draws* (``draw()``), it scores a draw
(``draw_log_prob(draws)``), and it turns a draw into the environment's action (``action_of(draws)``).
PPO stores the draws, not the actions: a draw is what the log-probability is a density of, so the
ratio pi / pi_old of a later update scores exactly what was sampled.
"""

from __future__ import annotations

import torch


class CategoricalActions(torch.distributions.Categorical):
    """A categorical policy over discrete actions: a draw is the action's index ``(batch,)``."""

    def draw(self) -> torch.Tensor:
        return self.sample()

    def draw_log_prob(self, draws: torch.Tensor) -> torch.Tensor:
        return self.log_prob(draws)

    def action_of(self, draws: torch.Tensor) -> torch.Tensor:
        return draws

    @property
    def greedy(self) -> torch.Tensor:
        """The most likely action ``(batch,)``."""
        return self.mode


class BoundedBeta:
    """A Beta distribution per action dimension, stretched onto ``[low, high]``: a policy on bounded actions.

    A Gaussian clipped to the bounds puts probability on the bounds themselves that its log-probability
    does not see; a Beta lives on the interval (Chou et al. 2017). ``alpha``, ``beta``: ``(batch, action_dim)``,
    both above 1, so the density is 0 at the bounds and has one peak, its ``mode``. A draw is the Beta's own
    sample in the unit box, ``(batch, action_dim)``; its action is ``low + (high - low) * draw``.
    Log-probabilities and entropies are those of the stretched density, summed over the dimensions: ``(batch,)``.

    A greedy drive takes the ``mean``, not the mode: as alpha or beta nears 1 the peak slides to a bound
    (steering at full lock) while the actions the policy samples, and learnt from, stay spread around the mean.
    """

    EDGE = 1e-6  # a draw on a bound has zero density; it is read just inside
    FLAT = 1e-6  # alpha + beta - 2 below it: the density is (all but) flat, its peak anywhere; the mode is the centre

    def __init__(self, alpha: torch.Tensor, beta: torch.Tensor, low: torch.Tensor, high: torch.Tensor):
        self.unit = torch.distributions.Beta(alpha, beta)
        self.low, self.width = low, high - low

    def draw(self) -> torch.Tensor:
        return self.unit.sample()

    def draw_log_prob(self, draws: torch.Tensor) -> torch.Tensor:
        return (self.unit.log_prob(draws.clamp(self.EDGE, 1 - self.EDGE)) - torch.log(self.width)).sum(-1)

    def action_of(self, draws: torch.Tensor) -> torch.Tensor:
        return self.low + self.width * draws

    def sample(self) -> torch.Tensor:
        """An action in the box ``(batch, action_dim)``."""
        return self.action_of(self.draw())

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """The density of actions in the box; PPO scores its stored draws instead (:meth:`draw_log_prob`)."""
        return self.draw_log_prob((actions - self.low) / self.width)

    def entropy(self) -> torch.Tensor:
        return (self.unit.entropy() + torch.log(self.width)).sum(-1)

    @property
    def mode(self) -> torch.Tensor:
        alpha, beta = self.unit.concentration1, self.unit.concentration0
        peaked = alpha + beta - 2
        unit_mode = torch.where(peaked > self.FLAT, (alpha - 1) / peaked.clamp(min=self.FLAT), 0.5)
        return self.action_of(unit_mode)

    @property
    def mean(self) -> torch.Tensor:
        return self.action_of(self.unit.mean)

    @property
    def greedy(self) -> torch.Tensor:
        """The action of a greedy drive: the mean (see above)."""
        return self.mean

