"""Policy-gradient methods, the lessons of notebook 07 put to work: the cross-entropy method, REINFORCE
with a learned baseline, and PPO on vectorised environments.

    result = cross_entropy_method(gym.make("CartPole-v1"), iterations=10, population=50, elite_fraction=0.2, seed=0)
    run = reinforce(gym.make("CartPole-v1"), episodes=300, seed=0)
    ppo = PPO(gym.vector.SyncVectorEnv([...]), seed=0); log = ppo.train(50_000)

Each runs the notebook's own definitions (``rl_course.lessons.policy_gradients``: ``elite_update``,
``returns_to_go``, ``policy_gradient_loss``, ``generalized_advantages``, ``clipped_surrogate_loss``).
Shapes: observations ``(batch, obs_dim)``, discrete actions ``(batch,)``, a rollout ``(T, n_envs)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rl_course.lessons.policy_gradients import (
    clipped_surrogate_loss,
    elite_update,
    generalized_advantages,
    policy_gradient_loss,
    returns_to_go,
)
from rl_course.network_blocks import frames_to_unit_range, mlp
from rl_course.networks import PIXEL_FEATURES, pixel_encoder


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
    episode (a new seed per member and iteration), and refits mean and std on the elite
    (``elite_update``). ``extra_std``, added to the refitted std and shrinking as 1/iteration, keeps
    the search from collapsing onto the first lucky elite.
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
        result.mean_scores.append(episode_return(env, linear_policy(mean), seed + 10_000 + iteration))
    result.mean, result.std = mean, std
    return result


# ------------------------------------------------------------- REINFORCE with a baseline
class CategoricalPolicy(nn.Module):
    """A stochastic policy over discrete actions: ``(batch, obs_dim)`` -> a Categorical distribution."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: tuple[int, ...] = (64,)):
        super().__init__()
        self.logits = mlp([obs_dim, *hidden, n_actions], nn.Tanh)

    def forward(self, observations: torch.Tensor) -> torch.distributions.Categorical:
        return torch.distributions.Categorical(logits=self.logits(observations))


class ValueNetwork(nn.Module):
    """V(s): ``(batch, obs_dim)`` -> ``(batch,)``."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (64,)):
        super().__init__()
        self.body = mlp([obs_dim, *hidden, 1], nn.Tanh)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.body(observations).squeeze(1)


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


def reinforce_losses(policy: CategoricalPolicy, value: ValueNetwork | None, episode: Episode,
                     gamma: float) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The policy-gradient loss of one episode (``policy_gradient_loss``) and the baseline's regression loss.

    Without a value network the baseline is 0: plain REINFORCE.
    """
    returns = torch.as_tensor(returns_to_go(episode.rewards, gamma), dtype=torch.float32)
    log_probs = policy(episode.observations).log_prob(episode.actions)
    if value is None:
        return policy_gradient_loss(log_probs, returns, torch.zeros_like(returns)), None
    baselines = value(episode.observations)
    return policy_gradient_loss(log_probs, returns, baselines), F.mse_loss(baselines, returns)


@dataclass
class ReinforceRun:
    """A REINFORCE run: its networks, and each training episode's return."""

    policy: CategoricalPolicy
    value: ValueNetwork | None
    returns: list[float] = field(default_factory=list)


def reinforce(env: gym.Env, episodes: int, seed: int, baseline: bool = True, gamma: float = 0.99,
              lr: float = 1e-2, lr_value: float = 1e-2, hidden: tuple[int, ...] = (64,)) -> ReinforceRun:
    """REINFORCE (Williams 1992), one gradient step per episode, with a learned value baseline or without.

    Episode i is reset with seed ``seed + i``; the networks start from ``torch.manual_seed(seed)``.
    """
    torch.manual_seed(seed)
    obs_dim, n_actions = env.observation_space.shape[0], env.action_space.n
    policy = CategoricalPolicy(obs_dim, n_actions, hidden)
    value = ValueNetwork(obs_dim, hidden) if baseline else None
    policy_opt = torch.optim.Adam(policy.parameters(), lr=lr)
    value_opt = torch.optim.Adam(value.parameters(), lr=lr_value) if value is not None else None
    run = ReinforceRun(policy, value)
    for i in range(episodes):
        episode = play_episode(env, policy, seed + i)
        policy_loss, value_loss = reinforce_losses(policy, value, episode, gamma)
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
                      gamma: float) -> float:
    """How noisy one episode's policy-gradient estimate is: the total variance over the episodes of the
    gradient of ``policy_gradient_loss`` with respect to the policy's parameters (the sum over the
    parameters of each one's variance), with the baseline ``value`` or none."""
    gradients = []
    for episode in episodes:
        loss, _ = reinforce_losses(policy, value, episode, gamma)
        grads = torch.autograd.grad(loss, list(policy.parameters()))
        gradients.append(torch.cat([g.flatten() for g in grads]))
    return float(torch.stack(gradients).var(dim=0).sum())


# ------------------------------------------------------------- PPO
class ActorCritic(nn.Module):
    """PPO's two networks for discrete actions: the policy's logits and V(s), each its own MLP."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        self.policy = CategoricalPolicy(obs_dim, n_actions, hidden)
        self.value = ValueNetwork(obs_dim, hidden)

    def policy_and_value(self, observations: torch.Tensor) -> tuple[torch.distributions.Categorical, torch.Tensor]:
        return self.policy(observations), self.value(observations)


class BoundedBeta:
    """A Beta distribution per action dimension, stretched onto ``[low, high]``: a policy on bounded actions.

    A Gaussian clipped to the bounds puts probability on the bounds themselves that its log-probability
    does not see; a Beta lives on the interval (Chou et al. 2017). ``alpha``, ``beta``: ``(batch, action_dim)``,
    both above 1, so the density is 0 at the bounds and has one peak, its ``mode``. Log-probabilities and
    entropies are summed over the dimensions: ``(batch,)``.

    A greedy drive takes the ``mean``, not the mode: as alpha or beta nears 1 the peak slides to a bound
    (steering at full lock) while the actions the policy samples, and learnt from, stay spread around the mean.
    """

    EDGE = 1e-6  # an action on a bound has zero density; it is read just inside

    def __init__(self, alpha: torch.Tensor, beta: torch.Tensor, low: torch.Tensor, high: torch.Tensor):
        self.unit = torch.distributions.Beta(alpha, beta)
        self.low, self.width = low, high - low

    def sample(self) -> torch.Tensor:
        return self.low + self.width * self.unit.sample()

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        unit = ((actions - self.low) / self.width).clamp(self.EDGE, 1 - self.EDGE)
        return (self.unit.log_prob(unit) - torch.log(self.width)).sum(-1)

    def entropy(self) -> torch.Tensor:
        return (self.unit.entropy() + torch.log(self.width)).sum(-1)

    @property
    def mode(self) -> torch.Tensor:
        alpha, beta = self.unit.concentration1, self.unit.concentration0
        return self.low + self.width * (alpha - 1) / (alpha + beta - 2)

    @property
    def mean(self) -> torch.Tensor:
        return self.low + self.width * self.unit.mean


def greedy_action(distribution) -> torch.Tensor:
    """The action of a greedy drive: a categorical policy's most likely action, a ``BoundedBeta``'s mean."""
    return distribution.mean if isinstance(distribution, BoundedBeta) else distribution.mode


class PixelActorCritic(nn.Module):
    """PPO's networks for frame stacks ``(batch, k, 64, 64)`` uint8: one encoder (``pixel_encoder``) under a
    Beta policy head over the bounded actions and a value head; both heads' gradients train the encoder."""

    def __init__(self, action_low: np.ndarray, action_high: np.ndarray, stack_size: int = 4, hidden: int = 256):
        super().__init__()
        self.encoder = pixel_encoder(stack_size)
        self.action_dim = len(action_low)
        self.policy_head = mlp([PIXEL_FEATURES, hidden, 2 * self.action_dim])
        self.value_head = mlp([PIXEL_FEATURES, hidden, 1])
        self.register_buffer("action_low", torch.as_tensor(action_low, dtype=torch.float32))
        self.register_buffer("action_high", torch.as_tensor(action_high, dtype=torch.float32))

    def policy(self, frames: torch.Tensor) -> BoundedBeta:
        return self._beta(self.policy_head(self.encoder(frames_to_unit_range(frames))))

    def value(self, frames: torch.Tensor) -> torch.Tensor:
        return self.value_head(self.encoder(frames_to_unit_range(frames))).squeeze(1)

    def policy_and_value(self, frames: torch.Tensor) -> tuple[BoundedBeta, torch.Tensor]:
        """Both heads on one pass of the encoder, as a learning step and acting need them."""
        features = self.encoder(frames_to_unit_range(frames))
        return self._beta(self.policy_head(features)), self.value_head(features).squeeze(1)

    def _beta(self, head: torch.Tensor) -> BoundedBeta:
        concentrations = F.softplus(head) + 1
        alpha, beta = concentrations.split(self.action_dim, dim=-1)
        return BoundedBeta(alpha, beta, self.action_low, self.action_high)


def ppo_networks(envs: gym.vector.VectorEnv, hidden: tuple[int, ...] = (64, 64)) -> nn.Module:
    """The networks for the environments' spaces: discrete actions on vectors, or bounded actions on frames."""
    observation_space, action_space = envs.single_observation_space, envs.single_action_space
    if isinstance(action_space, gym.spaces.Discrete) and len(observation_space.shape) == 1:
        return ActorCritic(observation_space.shape[0], int(action_space.n), hidden)
    if isinstance(action_space, gym.spaces.Box) and len(observation_space.shape) == 3:
        return PixelActorCritic(action_space.low, action_space.high, observation_space.shape[0], hidden[0])
    raise ValueError(f"PPO here plays discrete actions on vector observations or bounded actions on frame stacks; "
                     f"got {action_space} on observations of shape {observation_space.shape}")


@dataclass
class Rollout:
    """``T`` steps of ``n_envs`` environments: observations ``(T, n_envs, obs_dim)``, the rest ``(T, n_envs)``."""

    observations: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    next_values: torch.Tensor
    rewards: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor


class PPO:
    """PPO with the clipped surrogate (Schulman et al. 2017) on a vector of environments.

    The environments reset themselves in the same step as an episode ends
    (``gym.vector.AutoresetMode.SAME_STEP``): the step returns the next episode's first observation and
    keeps the last one in ``info["final_obs"]``, whose value a truncated step bootstraps from.
    Each update computes the advantages once (``generalized_advantages``), then takes ``epochs`` passes
    of ``minibatches`` steps on clipped surrogate + ``value_coef`` * value error - ``entropy_coef`` *
    entropy, with the advantages of each minibatch normalised and the gradient's norm clipped.
    The value is learnt on the rewards as :meth:`learnt_rewards` makes them: each clipped to
    ``[-reward_clip, reward_clip]`` where given, then times ``reward_scale``, so that a task's returns of
    hundreds do not swamp the policy's share of a shared encoder's gradient.
    """

    def __init__(self, envs: gym.vector.VectorEnv, seed: int, *, steps_per_rollout: int = 128, epochs: int = 4,
                 minibatches: int = 4, gamma: float = 0.99, lam: float = 0.95, clip: float = 0.2,
                 value_coef: float = 0.5, entropy_coef: float = 0.01, lr: float = 2.5e-4,
                 max_grad_norm: float = 0.5, hidden: tuple[int, ...] = (64, 64), reward_scale: float = 1.0,
                 reward_clip: float | None = None):
        torch.manual_seed(seed)
        self.envs, self.seed = envs, seed
        self.steps_per_rollout, self.epochs, self.minibatches = steps_per_rollout, epochs, minibatches
        self.gamma, self.lam, self.clip = gamma, lam, clip
        self.value_coef, self.entropy_coef, self.max_grad_norm = value_coef, entropy_coef, max_grad_norm
        if reward_scale <= 0 or (reward_clip is not None and reward_clip <= 0):
            raise ValueError(f"reward_scale and reward_clip are positive; got {reward_scale} and {reward_clip}")
        self.reward_scale, self.reward_clip = reward_scale, reward_clip
        self.networks = ppo_networks(envs, hidden)
        self.lr = lr
        self.optimizer = torch.optim.Adam(self.networks.parameters(), lr=lr, eps=1e-5)
        self.rng = np.random.default_rng(seed)
        self.total_steps = 0
        self.episode_returns: list[tuple[int, float]] = []  # (step, return) of each finished episode
        self._start(seed)

    def _start(self, seed: int) -> None:
        if self.envs.metadata.get("autoreset_mode") != gym.vector.AutoresetMode.SAME_STEP:
            raise ValueError("PPO's environments reset in the step an episode ends: build the vector env with "
                             "autoreset_mode=gym.vector.AutoresetMode.SAME_STEP")
        observation, _ = self.envs.reset(seed=seed)
        self.observation = torch.as_tensor(observation)
        self._running = np.zeros(self.envs.num_envs)

    def collect(self) -> Rollout:
        """Play ``steps_per_rollout`` steps in every environment with the current policy."""
        rows = {name: [] for name in Rollout.__dataclass_fields__}
        for _ in range(self.steps_per_rollout):
            with torch.no_grad():
                distribution, values = self.networks.policy_and_value(self.observation)
                actions = distribution.sample()
            observation, rewards, terminated, truncated, info = self.envs.step(actions.numpy())
            following = torch.as_tensor(observation)
            last = following.clone()  # the next state of this step: the final one where an episode ended
            if "final_obs" in info:
                for k in np.flatnonzero(info["_final_obs"]):
                    last[k] = torch.as_tensor(info["final_obs"][k])
            with torch.no_grad():
                next_values = self.networks.value(last)
            for name, value in (("observations", self.observation), ("actions", actions),
                                ("log_probs", distribution.log_prob(actions)), ("values", values),
                                ("next_values", next_values), ("rewards", torch.as_tensor(rewards)),
                                ("terminated", torch.as_tensor(terminated)), ("truncated", torch.as_tensor(truncated))):
                rows[name].append(value if name in ("observations", "actions") else value.float())
            self._count_episodes(rewards, terminated | truncated)
            self.observation = following
        return Rollout(**{name: torch.stack(values) for name, values in rows.items()})

    def _count_episodes(self, rewards, ended) -> None:
        self.total_steps += self.envs.num_envs
        self._running += rewards
        for k in np.flatnonzero(ended):
            self.episode_returns.append((self.total_steps, float(self._running[k])))
            self._running[k] = 0.0

    def learnt_rewards(self, rewards: torch.Tensor) -> torch.Tensor:
        """The rewards the value and the advantages are computed on: clipped where asked, then scaled."""
        if self.reward_clip is not None:
            rewards = rewards.clamp(-self.reward_clip, self.reward_clip)
        return rewards * self.reward_scale

    def update(self, rollout: Rollout) -> dict[str, float]:
        """``epochs`` passes over the rollout in minibatches; the means of the losses, clip fraction and KL."""
        advantages = generalized_advantages(self.learnt_rewards(rollout.rewards), rollout.values, rollout.next_values,
                                            rollout.terminated, rollout.truncated, self.gamma, self.lam)
        returns = advantages + rollout.values
        flat = lambda tensor: tensor.reshape(-1, *tensor.shape[2:])
        observations, actions = flat(rollout.observations), flat(rollout.actions)
        old_log_probs = flat(rollout.log_probs)
        advantages, returns = flat(advantages), flat(returns)
        size = len(actions)
        logged = {"policy_loss": [], "value_loss": [], "entropy": [], "clip_fraction": [], "approx_kl": []}
        for _ in range(self.epochs):
            for rows in np.array_split(self.rng.permutation(size), self.minibatches):
                rows = torch.as_tensor(rows)
                distribution, values = self.networks.policy_and_value(observations[rows])
                log_probs = distribution.log_prob(actions[rows])
                batch_advantages = advantages[rows]
                batch_advantages = (batch_advantages - batch_advantages.mean()) / (batch_advantages.std() + 1e-8)
                policy_loss = clipped_surrogate_loss(log_probs, old_log_probs[rows], batch_advantages, self.clip)
                value_loss = F.mse_loss(values, returns[rows])
                entropy = distribution.entropy().mean()
                loss = policy_loss + self.value_coef * value_loss - self.entropy_coef * entropy
                self.optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(self.networks.parameters(), self.max_grad_norm)
                self.optimizer.step()
                with torch.no_grad():
                    log_ratio = log_probs - old_log_probs[rows]
                    logged["clip_fraction"].append(float(((log_ratio.exp() - 1).abs() > self.clip).float().mean()))
                    logged["approx_kl"].append(float(((log_ratio.exp() - 1) - log_ratio).mean()))
                logged["policy_loss"].append(policy_loss.item())
                logged["value_loss"].append(value_loss.item())
                logged["entropy"].append(entropy.item())
        return {name: float(np.mean(values)) for name, values in logged.items()}

    def train(self, total_steps: int) -> list[dict[str, float]]:
        """Collect and update until ``total_steps`` environment steps (over all environments); each update's figures."""
        log = []
        while self.total_steps < total_steps:
            figures = self.update(self.collect())
            log.append({"step": self.total_steps, **figures})
        return log

    def policy(self):
        """The greedy policy for one environment: ``observation -> action``, by :func:`greedy_action`."""
        discrete = isinstance(self.envs.single_action_space, gym.spaces.Discrete)

        def act(observation):
            with torch.no_grad():
                action = greedy_action(self.networks.policy(torch.as_tensor(observation).unsqueeze(0)))[0]
            return int(action) if discrete else action.numpy()
        return act


def cartpole_envs(n_envs: int) -> gym.vector.SyncVectorEnv:
    """``n_envs`` CartPoles that reset in the step an episode ends, as :class:`PPO` needs."""
    return gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1") for _ in range(n_envs)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)

