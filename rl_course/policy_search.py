"""Policy search from whole episodes, the first lessons of notebook 07 put to work: the cross-entropy method
(no gradient at all) and REINFORCE with a learned baseline.

    result = cross_entropy_method(gym.make("CartPole-v1"), iterations=10, population=50, elite_fraction=0.2, seed=0)
    run = reinforce(gym.make("CartPole-v1"), episodes=300, seed=0)

Each runs the notebook's own definitions (``rl_course.lessons.policy_gradients``: ``elite_update``,
``returns_to_go``, ``policy_gradient_loss``); PPO, the notebook's last method, is :mod:`rl_course.ppo`.
Shapes: observations ``(T, obs_dim)``, discrete actions ``(T,)``, rewards ``(T,)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from rl_course.lessons.policy_gradients import elite_update, policy_gradient_loss, returns_to_go
from rl_course.networks import CategoricalPolicy, ValueNetwork
from rl_course.seeding import drawing_from


# ------------------------------------------------------------- the cross-entropy method
def linear_policy(parameters: np.ndarray):
    """CartPole's linear policy: push right when ``w . s + b > 0``; ``parameters`` = (w, b), ``(obs_dim + 1,)``."""
    weights, bias = parameters[:-1], parameters[-1]
    return lambda observation: int(observation @ weights + bias > 0)


def episode_return(env: gym.Env, policy, seed: int) -> float:
    """The undiscounted return of one episode of ``policy`` (observation -> action) from ``env.reset(seed=seed)``."""
    observation, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        total += float(reward)
        done = terminated or truncated
    return total


@dataclass
class CEMResult:
    """What the cross-entropy method found: its last mean and std, and per iteration the population's mean
    score, the elite's mean score and the score of the mean parameters."""

    mean: np.ndarray
    std: np.ndarray
    population_scores: list[float] = field(default_factory=list)
    elite_scores: list[float] = field(default_factory=list)
    mean_scores: list[float] = field(default_factory=list)


def cross_entropy_method(env: gym.Env, iterations: int, population: int, elite_fraction: float, seed: int,
                         initial_std: float = 1.0, extra_std: float = 0.1) -> CEMResult:
    """Search a linear policy's parameters by the cross-entropy method (Szita and Lőrincz 2006).

    Each iteration draws ``population`` parameter vectors from N(mean, std^2), scores each on one
    episode (a new seed per member and iteration, and one more for the refitted mean), and refits mean
    and std on the elite (``elite_update``). ``extra_std``, added to the refitted std and shrinking as
    1/iteration, keeps the search from collapsing onto the first lucky elite.
    """
    rng = np.random.default_rng(seed)
    n_parameters = env.observation_space.shape[0] + 1
    mean, std = np.zeros(n_parameters), np.full(n_parameters, initial_std)
    result = CEMResult(mean, std)
    for iteration in range(iterations):
        members = mean + std * rng.standard_normal((population, n_parameters))
        first = seed + iteration * population
        scores = np.array([episode_return(env, linear_policy(member), first + k) for k, member in enumerate(members)])
        elite_mean, elite_std = elite_update(members, scores, elite_fraction)
        mean, std = elite_mean, elite_std + extra_std / (iteration + 1)
        n_elite = max(1, round(elite_fraction * population))
        result.population_scores.append(float(scores.mean()))
        result.elite_scores.append(float(np.sort(scores)[-n_elite:].mean()))
        # the mean's episodes after every member's: no seed is played twice
        result.mean_scores.append(episode_return(env, linear_policy(mean), seed + iterations * population + iteration))
    result.mean, result.std = mean, std
    return result


# ------------------------------------------------------------- REINFORCE with a baseline
@dataclass
class Episode:
    """One episode of a stochastic policy: observations ``(T, obs_dim)``, actions ``(T,)``, rewards ``(T,)``."""

    observations: torch.Tensor
    actions: torch.Tensor
    rewards: np.ndarray


def play_episode(env: gym.Env, policy: CategoricalPolicy, seed: int) -> Episode:
    """One episode with actions sampled from ``policy`` (torch's generator), from ``env.reset(seed=seed)``."""
    observation, _ = env.reset(seed=seed)
    observations, actions, rewards, done = [], [], [], False
    while not done:
        state = torch.as_tensor(observation, dtype=torch.float32)
        with torch.no_grad():
            action = int(policy(state.unsqueeze(0)).sample())
        observation, reward, terminated, truncated, _ = env.step(action)
        observations.append(state)
        actions.append(action)
        rewards.append(float(reward))
        done = terminated or truncated
    return Episode(torch.stack(observations), torch.tensor(actions), np.array(rewards))


def reinforce_losses(policy: CategoricalPolicy, value: ValueNetwork | None, episode: Episode, gamma: float,
                     horizon: int) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The policy-gradient loss of one episode and the baseline's regression loss.

    ``policy_gradient_loss`` is a mean over the episode's T steps: times T / ``horizon`` (the task's
    longest episode) it is the episode's sum over one constant, so that its gradient is the policy
    gradient's estimate up to that constant, however long the actions made the episode (a mean over a
    T they decide would not be). Without a value network the baseline is 0: plain REINFORCE.
    """
    returns = torch.as_tensor(returns_to_go(episode.rewards, gamma), dtype=torch.float32)
    log_probs = policy(episode.observations).log_prob(episode.actions)
    per_horizon = len(returns) / horizon
    if value is None:
        return per_horizon * policy_gradient_loss(log_probs, returns, torch.zeros_like(returns)), None
    baselines = value(episode.observations)
    return per_horizon * policy_gradient_loss(log_probs, returns, baselines), F.mse_loss(baselines, returns)


def horizon_of(env: gym.Env) -> int:
    """The task's longest episode, its time limit: what REINFORCE's loss divides an episode's sum by."""
    limit = env.spec.max_episode_steps if env.spec is not None else None
    if not limit:
        raise ValueError("REINFORCE divides each episode's loss by the task's longest episode: give an environment "
                         "with a time limit (gym.make sets the task's own)")
    return limit


@dataclass
class ReinforceRun:
    """A REINFORCE run: its networks, and each training episode's return."""

    policy: CategoricalPolicy
    value: ValueNetwork | None
    returns: list[float] = field(default_factory=list)


def reinforce(env: gym.Env, episodes: int, seed: int, baseline: bool = True, gamma: float = 0.99,
              lr: float = 1e-2, lr_value: float = 1e-2, hidden: tuple[int, ...] = (64,)) -> ReinforceRun:
    """REINFORCE (Williams 1992), one gradient step per episode, with a learned value baseline or without.

    Episode i is reset with seed ``seed + i``; the networks' initialisation and the actions' draws come from a
    torch generator seeded with ``seed`` (:func:`rl_course.seeding.drawing_from`), torch's global one untouched.
    """
    with drawing_from(torch.Generator().manual_seed(seed)):
        obs_dim, n_actions = env.observation_space.shape[0], env.action_space.n
        policy = CategoricalPolicy(obs_dim, n_actions, hidden)
        value = ValueNetwork(obs_dim, hidden) if baseline else None
        policy_opt = torch.optim.Adam(policy.parameters(), lr=lr)
        value_opt = torch.optim.Adam(value.parameters(), lr=lr_value) if value is not None else None
        run = ReinforceRun(policy, value)
        for i in range(episodes):
            episode = play_episode(env, policy, seed + i)
            policy_loss, value_loss = reinforce_losses(policy, value, episode, gamma, horizon_of(env))
            policy_opt.zero_grad()
            policy_loss.backward()
            policy_opt.step()
            if value_opt is not None:
                value_opt.zero_grad()
                value_loss.backward()
                value_opt.step()
            run.returns.append(float(episode.rewards.sum()))
        return run


def gradient_variance(policy: CategoricalPolicy, value: ValueNetwork | None, episodes: list[Episode],
                      gamma: float, horizon: int) -> float:
    """How noisy one episode's policy-gradient estimate is: the total variance over the episodes of the
    gradient of REINFORCE's loss (:func:`reinforce_losses`, over ``horizon``) with respect to the policy's
    parameters (the sum over the parameters of each one's variance), with the baseline ``value`` or none."""
    gradients = []
    for episode in episodes:
        loss, _ = reinforce_losses(policy, value, episode, gamma, horizon)
        grads = torch.autograd.grad(loss, list(policy.parameters()))
        gradients.append(torch.cat([g.flatten() for g in grads]))
    return float(torch.stack(gradients).var(dim=0).sum())
