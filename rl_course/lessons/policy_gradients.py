"""The lessons of notebook 07, policy gradients: the functions its TODO cells define, and nothing else;
statement for statement the notebook's solutions (a test compares them).

From no gradient at all (the cross-entropy method) to REINFORCE with a baseline (Williams 1992) and
PPO's generalised advantages, clipped surrogate and whole loss (Schulman et al. 2016, 2017). Shapes: a population
of policy parameters ``(population, n_parameters)``, its scores ``(population,)``; one episode's
rewards and returns ``(T,)``; a batch of log-probabilities, returns, baselines and advantages
``(batch,)``; a rollout of ``n_envs`` environments ``(T, n_envs)``.
"""

from __future__ import annotations

import numpy as np
import torch


def elite_update(population: np.ndarray, scores: np.ndarray, elite_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The cross-entropy method's refit: the mean and the standard deviation, per parameter, of the elite.

    The elite are the best-scoring ``elite_fraction`` of the population (rounded, at least one member);
    the standard deviation is the elite's own (NumPy's default, ``ddof=0``). Returns two arrays
    ``(n_parameters,)``: the distribution the next population is drawn from.
    """
    n_elite = max(1, round(elite_fraction * len(scores)))
    elite = population[np.argsort(scores)[-n_elite:]]
    return elite.mean(axis=0), elite.std(axis=0)


def returns_to_go(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + gamma r_{t+1} + gamma^2 r_{t+2} + ... to the episode's end: ``(T,)`` -> ``(T,)`` floats.

    Computed backwards, G_t = r_t + gamma G_{t+1} with nothing after the last step: the action at t
    is credited with what follows it, not with the rewards before it.
    """
    returns = np.zeros(len(rewards))
    future = 0.0
    for t in reversed(range(len(rewards))):
        future = rewards[t] + gamma * future
        returns[t] = future
    return returns


def policy_gradient_loss(log_probs: torch.Tensor, returns: torch.Tensor, baselines: torch.Tensor) -> torch.Tensor:
    """REINFORCE with a baseline as a loss: -mean(log pi(a_t | s_t) (G_t - b(s_t))).

    Its gradient is the policy gradient's estimate, the log-derivative trick. The baseline only
    centres the returns: it takes no gradient from this loss (it learns by its own regression).
    """
    advantages = returns - baselines.detach()
    return -(log_probs * advantages).mean()


def generalized_advantages(rewards: torch.Tensor, values: torch.Tensor, next_values: torch.Tensor,
                           terminated: torch.Tensor, truncated: torch.Tensor, gamma: float,
                           lam: float) -> torch.Tensor:
    """Generalised advantage estimation over a rollout ``(T, n_envs)``; returns the advantages ``(T, n_envs)``.

    delta_t = r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t), with ``next_values[t]`` = V(s_{t+1}) of
    step t's own next state (a truncated episode's last state too); then backwards
    A_t = delta_t + gamma lam (1 - done_t) A_{t+1}, where done_t (terminated or truncated) ends the sum,
    since the next step belongs to another episode, and nothing follows the rollout's last step.
    """
    deltas = rewards + gamma * (1 - terminated) * next_values - values
    advantages = torch.zeros_like(rewards)
    following = torch.zeros_like(rewards[0])
    for t in reversed(range(len(rewards))):
        following = deltas[t] + gamma * lam * (1 - torch.maximum(terminated[t], truncated[t])) * following
        advantages[t] = following
    return advantages


def clipped_surrogate_loss(log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor,
                           clip: float) -> torch.Tensor:
    """PPO's clipped surrogate objective as a loss: -mean(min(rho A, clip(rho, 1 - clip, 1 + clip) A)).

    rho = pi(a | s) / pi_old(a | s) = exp(log_probs - old_log_probs); the old policy's log-probabilities
    and the advantages are data, without gradient. The minimum takes the clipped term only where it is
    the more pessimistic: a step gains nothing by moving rho beyond the clip range.
    """
    ratio = torch.exp(log_probs - old_log_probs.detach())
    return -torch.min(ratio * advantages, ratio.clamp(1 - clip, 1 + clip) * advantages).mean()


def ppo_loss(log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor, values: torch.Tensor,
             old_values: torch.Tensor, entropies: torch.Tensor, clip: float, value_coef: float,
             entropy_coef: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """PPO's whole loss on one minibatch: ``(loss, policy_loss, value_loss)``, scalar tensors (the parts for the logs).

    loss = clipped surrogate + value_coef * value loss - entropy_coef * mean entropy. The surrogate takes the
    minibatch's advantages normalised to mean 0 and standard deviation 1 (one sample has no spread: kept as
    it is); the value regresses the returns advantages + old_values, the advantages as they came (a return
    is in the rewards' units, not the normalised ones'). The entropy is subtracted: minimising the loss
    raises it. Every input is ``(batch,)``; the old log-probabilities, advantages and old values are data.
    """
    returns = advantages + old_values
    if len(advantages) > 1:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    policy_loss = clipped_surrogate_loss(log_probs, old_log_probs, advantages, clip)
    value_loss = (values - returns).pow(2).mean()
    loss = policy_loss + value_coef * value_loss - entropy_coef * entropies.mean()
    return loss, policy_loss, value_loss
