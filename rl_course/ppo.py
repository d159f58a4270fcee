"""PPO, notebook 07's last method put to work: on CartPoles that reset themselves, and on whole seeded
CarRacing episodes from pixels, both through the agents' one training machinery (:class:`rl_course.agents.Agent`).

    ppo = PPO(cartpole_envs(8), seed=0); metrics = ppo.train(50_000)
    car = build_ppo_agent(pretrained.entry_of("carracing-ppo"), seed=0)
    metrics = car.train(240_000, eval_every=10_000, eval_seeds=range(20_000, 20_005), eval_env=env,
                        checkpoint_path=Path("runs/ppo.pt"), checkpoint_every=1, snapshot_dir=Path("runs/snapshots"))

Each update runs the notebook's own definitions (``rl_course.lessons.policy_gradients``:
``generalized_advantages``, and ``ppo_loss`` on its ``clipped_surrogate_loss``) in :func:`ppo_update`.
Shapes: a rollout ``(T, n_envs)`` of observations ``(T, n_envs, *obs_shape)`` and draws ``(T, n_envs)``
(discrete) or ``(T, n_envs, action_dim)``.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, fields
from functools import partial

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rl_course import schedules
from rl_course.agents import Agent, TrainingRun
from rl_course.lessons.policy_gradients import generalized_advantages, ppo_loss
from rl_course.metrics import MetricsLog
from rl_course.networks import ppo_networks
from rl_course.seeding import drawing_from

ACTOR_CRITIC = "actor_critic"  # the name the weights files keep PPO's networks under
TRACKS_PER_SEED = 1_000_000  # the training seeds' spacing: seed s trains on tracks from TRACKS_PER_SEED * (s + 1) on,
# far from every evaluation's, validation's and test's


@dataclass
class Rollout:
    """``T`` steps of ``n_envs`` environments, each field ``(T, n_envs, ...)``: the observations, the policy's
    draws (what its log-probabilities are densities of) and their log-probabilities, V(s) and V(s'), the
    rewards, and the two ways an episode ends."""

    observations: torch.Tensor
    draws: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    next_values: torch.Tensor
    rewards: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor


ROLLOUT_FIELDS = tuple(field.name for field in fields(Rollout))


def ppo_update(actor_critic: nn.Module, optimizer: torch.optim.Optimizer, rollout: Rollout, advantages: torch.Tensor,
               rng: np.random.Generator, *, epochs: int, minibatches: int, clip: float, value_coef: float,
               entropy_coef: float, max_grad_norm: float) -> dict[str, float]:
    """PPO's learning from one rollout: ``epochs`` passes over its steps in ``minibatches`` shuffled minibatches,
    each one gradient step on the lesson's ``ppo_loss`` (clipped surrogate on the minibatch's normalised
    advantages + ``value_coef`` * the value's error on the returns advantages + V(s) - ``entropy_coef`` *
    entropy), the gradient's norm clipped to ``max_grad_norm``. ``advantages``: ``(T, n_envs)``, like the
    rollout's fields.

    Returns the means over every minibatch step of the losses, the entropy, the clip fraction (the share of
    samples whose ratio lay outside [1 - clip, 1 + clip]) and the approximate KL of the old policy from the
    current one, each measured before its step.
    """
    flat = lambda tensor: tensor.reshape(-1, *tensor.shape[2:])
    observations, draws, old_log_probs = flat(rollout.observations), flat(rollout.draws), flat(rollout.log_probs)
    old_values, advantages = flat(rollout.values), flat(advantages)
    logged = {"policy_loss": [], "value_loss": [], "entropy": [], "clip_fraction": [], "approx_kl": []}
    for _ in range(epochs):
        for rows in np.array_split(rng.permutation(len(draws)), minibatches):
            if len(rows) == 0:  # more minibatches than samples: the empty ones have nothing to learn from
                continue
            rows = torch.as_tensor(rows, device=draws.device)
            distribution, values = actor_critic.policy_and_value(observations[rows])
            log_probs, entropies = distribution.draw_log_prob(draws[rows]), distribution.entropy()
            whole_loss, policy_loss, value_loss = ppo_loss(log_probs, old_log_probs[rows], advantages[rows], values,
                                                           old_values[rows], entropies, clip, value_coef,
                                                           entropy_coef)
            optimizer.zero_grad()
            whole_loss.backward()
            nn.utils.clip_grad_norm_(actor_critic.parameters(), max_grad_norm)
            optimizer.step()
            with torch.no_grad():
                log_ratio = log_probs - old_log_probs[rows]
                logged["clip_fraction"].append(float(((log_ratio.exp() - 1).abs() > clip).float().mean()))
                logged["approx_kl"].append(float(((log_ratio.exp() - 1) - log_ratio).mean()))
            logged["policy_loss"].append(policy_loss.item())
            logged["value_loss"].append(value_loss.item())
            logged["entropy"].append(entropies.mean().item())
    return {name: float(np.mean(values)) for name, values in logged.items()}


class PPOBaseAgent(Agent):
    """What both PPOs share: the actor-critic, its Adam, :func:`ppo_update`, the greedy policy, its own torch
    stream of draws; a subclass brings how a rollout is played (:meth:`collect`).

    Each :meth:`advance` plays one rollout and learns from it; every update's figures are a row of the metrics.
    """

    HYPERPARAMETERS = ("seed", "n_envs", "epochs", "minibatches", "gamma", "lam", "clip", "value_coef",
                       "entropy_coef", "lr", "anneal_lr_over", "max_grad_norm", "reward_scale", "reward_clip")
    COUNTERS = (*Agent.COUNTERS, "rollouts")
    RESUMES = False  # whether a checkpoint between two rollouts resumes the run exactly
    loss_log_every = 1  # each update's figures, a row of their own

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, n_envs: int, seed: int, *,
                 epochs: int = 4, minibatches: int = 4, gamma: float = 0.99, lam: float = 0.95, clip: float = 0.2,
                 value_coef: float = 0.5, entropy_coef: float = 0.01, lr: float = 2.5e-4,
                 anneal_lr_over: int | None = None, max_grad_norm: float = 0.5, hidden: tuple[int, ...] = (64, 64),
                 reward_scale: float = 1.0, reward_clip: float | None = None,
                 device: str | torch.device | None = None, metrics: MetricsLog | None = None):
        """
        Args:
            observation_space, action_space: one environment's spaces: they choose the networks
                (:func:`rl_course.networks.ppo_networks`).
            n_envs: the environments a rollout plays side by side.
            seed: seeds the networks' initialisation and the actions' draws (a torch generator of the agent's
                own) and the minibatches' shuffling.
            epochs: passes over each rollout; minibatches: the minibatches of each pass.
            gamma: the discount; lam: GAE's lambda, between the one-step TD error (0) and the Monte Carlo return (1).
            clip: the clip range epsilon: the ratio pi / pi_old counts within [1 - clip, 1 + clip].
            value_coef: the value error's weight in the loss; entropy_coef: the entropy bonus's weight.
            lr: Adam's learning rate; anneal_lr_over: where given, it falls linearly from ``lr`` to 0 over so
                many agent steps (the run's), as in the PPO paper's Atari runs.
            max_grad_norm: the gradient's norm is clipped to it.
            hidden: the networks' hidden sizes (the pixel networks' heads take the first).
            reward_scale, reward_clip: the value and the advantages are learnt on the rewards clipped to
                ``[-reward_clip, reward_clip]`` where given, then times ``reward_scale``
                (:meth:`clipped_scaled_rewards`), so that a task's returns of hundreds do not swamp the
                policy's share of a shared encoder's gradient.
            device, metrics: as for :class:`rl_course.agents.Agent`.
        """
        super().__init__(seed, device, metrics)
        if reward_scale <= 0 or (reward_clip is not None and reward_clip <= 0):
            raise ValueError(f"reward_scale and reward_clip are positive; got {reward_scale} and {reward_clip}")
        if anneal_lr_over is not None and anneal_lr_over <= 0:
            raise ValueError(f"anneal_lr_over is the agent steps the learning rate falls over, above 0; "
                             f"got {anneal_lr_over}")
        self.observation_space, self.action_space, self.n_envs = observation_space, action_space, n_envs
        self.epochs, self.minibatches, self.gamma, self.lam, self.clip = epochs, minibatches, gamma, lam, clip
        self.value_coef, self.entropy_coef, self.max_grad_norm = value_coef, entropy_coef, max_grad_norm
        self.reward_scale, self.reward_clip = reward_scale, reward_clip
        self.lr, self.anneal_lr_over = lr, anneal_lr_over
        if anneal_lr_over is not None:
            self.lr_at = partial(schedules.linear, start_step=0, end_step=anneal_lr_over, start_value=lr,
                                 end_value=0.0)
        self.draw_stream = torch.Generator().manual_seed(seed)
        with drawing_from(self.draw_stream):
            self.actor_critic = ppo_networks(observation_space, action_space, hidden).to(self.device)
        self.optimizer = torch.optim.Adam(self.actor_critic.parameters(), lr=lr, eps=1e-5)
        self.networks, self.optimizers = {ACTOR_CRITIC: self.actor_critic}, {ACTOR_CRITIC: self.optimizer}
        self.rollouts = 0

    def torch_generators(self) -> dict[str, torch.Generator]:
        return {"draws": self.draw_stream}

    @abstractmethod
    def collect(self, run: TrainingRun) -> Rollout:
        """Play one rollout with the current policy, counting its steps and telling ``run`` of its episodes."""

    def act(self, observations: torch.Tensor):
        """The policy's draws for a batch of observations, their log-probabilities, V(s) and the actions to play."""
        with torch.no_grad():
            distribution, values = self.actor_critic.policy_and_value(observations.to(self.device))
            with drawing_from(self.draw_stream):
                draws = distribution.draw()
            return draws, distribution.draw_log_prob(draws), values, distribution.action_of(draws).cpu().numpy()

    def advance(self, run: TrainingRun) -> bool:
        """One rollout and PPO's update on it; True where a checkpoint now resumes exactly (:attr:`RESUMES`)."""
        self.follow_lr_schedule()
        run.add_losses(self.update(self.collect(run)))
        self.rollouts += 1
        return self.RESUMES

    def clipped_scaled_rewards(self, rewards: torch.Tensor) -> torch.Tensor:
        """The rewards the value and the advantages are computed on: clipped where asked, then scaled."""
        if self.reward_clip is not None:
            rewards = rewards.clamp(-self.reward_clip, self.reward_clip)
        return rewards * self.reward_scale

    def update(self, rollout: Rollout) -> dict[str, float]:
        """The advantages of the rollout (``generalized_advantages``), then :func:`ppo_update`; its figures."""
        advantages = generalized_advantages(self.clipped_scaled_rewards(rollout.rewards), rollout.values,
                                            rollout.next_values, rollout.terminated, rollout.truncated,
                                            self.gamma, self.lam)
        return ppo_update(self.actor_critic, self.optimizer, rollout, advantages, self.rng, epochs=self.epochs,
                          minibatches=self.minibatches, clip=self.clip, value_coef=self.value_coef,
                          entropy_coef=self.entropy_coef, max_grad_norm=self.max_grad_norm)

    def greedy_policy(self):
        """For one environment, ``observation -> action``: the distribution's greedy action (a categorical
        policy's most likely action, a Beta's mean)."""
        discrete = isinstance(self.action_space, gym.spaces.Discrete)

        def act(observation):
            with torch.no_grad():
                frames = torch.as_tensor(observation, device=self.device).unsqueeze(0)
                action = self.actor_critic.policy(frames).greedy[0]
            return int(action) if discrete else action.cpu().numpy()
        return act

    def train(self, total_steps: int, **run_options) -> MetricsLog:
        if run_options.get("checkpoint_path") is not None and not self.RESUMES:
            raise ValueError(f"{type(self).__name__} cannot resume exactly: its environments' episodes in "
                             "progress are not in a checkpoint; train without checkpoint_path (or use EpisodicPPO)")
        return super().train(total_steps, **run_options)


class PPO(PPOBaseAgent):
    """PPO with the clipped surrogate (Schulman et al. 2017) on a vector of environments, ``steps_per_rollout``
    steps of each a rollout.

    The environments reset themselves in the same step as an episode ends
    (``gym.vector.AutoresetMode.SAME_STEP``): the step returns the next episode's first observation and
    keeps the last one in ``info["final_obs"]``, whose value a truncated step bootstraps from. The first
    :meth:`train` resets them with the seed; a later one continues their episodes.
    """

    HYPERPARAMETERS = (*PPOBaseAgent.HYPERPARAMETERS, "steps_per_rollout")

    def __init__(self, envs: gym.vector.VectorEnv, seed: int, *, steps_per_rollout: int = 128, **settings):
        """
        Args:
            envs: the vector of environments, built with ``autoreset_mode=gym.vector.AutoresetMode.SAME_STEP``.
            steps_per_rollout: the steps of each environment in one rollout.
            seed, settings: as for :class:`PPOBaseAgent`.
        """
        if envs.metadata.get("autoreset_mode") != gym.vector.AutoresetMode.SAME_STEP:
            raise ValueError("PPO's environments reset in the step an episode ends: build the vector env with "
                             "autoreset_mode=gym.vector.AutoresetMode.SAME_STEP")
        super().__init__(envs.single_observation_space, envs.single_action_space, envs.num_envs, seed, **settings)
        self.envs, self.steps_per_rollout = envs, steps_per_rollout
        self.observation = None  # the environments' current observations, once reset
        self.episode_returns, self.episode_lengths = np.zeros(envs.num_envs), np.zeros(envs.num_envs, dtype=int)

    def start_training(self) -> None:
        if self.observation is None:
            observation, _ = self.envs.reset(seed=self.seed)
            self.observation = torch.as_tensor(observation)

    def collect(self, run: TrainingRun) -> Rollout:
        """``steps_per_rollout`` steps in every environment with the current policy."""
        rows = {name: [] for name in ROLLOUT_FIELDS}
        for _ in range(self.steps_per_rollout):
            draws, log_probs, values, actions = self.act(self.observation)
            observation, rewards, terminated, truncated, info = self.envs.step(actions)
            following = torch.as_tensor(observation)
            last = following.clone()  # the next state of this step: the final one where an episode ended
            if "final_obs" in info:
                for k in np.flatnonzero(info["_final_obs"]):
                    last[k] = torch.as_tensor(info["final_obs"][k])
            with torch.no_grad():
                next_values = self.actor_critic.value(last.to(self.device))
            for name, value in (("observations", self.observation), ("draws", draws), ("log_probs", log_probs),
                                ("values", values), ("next_values", next_values), ("rewards", rewards),
                                ("terminated", terminated), ("truncated", truncated)):
                value = torch.as_tensor(value, device=self.device)
                rows[name].append(value if name in ("observations", "draws") else value.float())
            self._count(run, rewards, terminated | truncated)
            self.observation = following
        return Rollout(**{name: torch.stack(values) for name, values in rows.items()})

    def _count(self, run: TrainingRun, rewards: np.ndarray, ended: np.ndarray) -> None:
        self.total_time_step += self.n_envs
        run.count_steps(self.n_envs)
        self.episode_returns += rewards
        self.episode_lengths += 1
        for k in np.flatnonzero(ended):
            run.end_episode(float(self.episode_returns[k]), int(self.episode_lengths[k]))
            self.episode_returns[k], self.episode_lengths[k] = 0.0, 0


class EpisodicPPO(PPOBaseAgent):
    """PPO whose every rollout plays one whole episode in each environment, each from a seeded reset.

    A CarRacing episode is 250 agent steps of rendering, and no environment's state can be saved in the
    middle of one. So each rollout plays one whole episode in each environment, from a reset with a seed
    of its own, and a checkpoint between rollouts resumes exactly: a resumed run plays the same tracks with
    the same random draws as one that never stopped.

    Rollout ``r`` drives the tracks ``first_track + r * n_envs + k`` for environments ``k = 0 .. n_envs - 1``.
    The episodes lie end to end in one column, ``(T, 1)`` with T their steps together; each episode's
    last step is terminated or truncated, where ``generalized_advantages`` ends the sum. The environments
    are stepped one by one, their networks' passes batched.
    """

    HYPERPARAMETERS = (*PPOBaseAgent.HYPERPARAMETERS, "first_track")
    RESUMES = True

    def __init__(self, envs: Sequence[gym.Env], seed: int, first_track: int, **settings):
        """
        Args:
            envs: the environments (plain ones, that do not reset themselves), one episode each a rollout.
            first_track: the seed of rollout 0's first track.
            seed, settings: as for :class:`PPOBaseAgent`.
        """
        if isinstance(envs, gym.vector.VectorEnv) or not list(envs):
            raise ValueError("EpisodicPPO plays a list of environments (not a vector env), at least one")
        envs = list(envs)
        super().__init__(envs[0].observation_space, envs[0].action_space, len(envs), seed, **settings)
        self.envs, self.first_track = envs, first_track

    def collect(self, run: TrainingRun) -> Rollout:
        """One episode in each environment with the current policy, stepped side by side."""
        first = self.first_track + self.rollouts * self.n_envs
        observations = [torch.as_tensor(env.reset(seed=first + k)[0]) for k, env in enumerate(self.envs)]
        columns = [{name: [] for name in ROLLOUT_FIELDS} for _ in self.envs]
        returns, live = np.zeros(self.n_envs), list(range(self.n_envs))
        while live:
            states = torch.stack([observations[k] for k in live])
            draws, log_probs, values, actions = self.act(states)
            still_live = []
            for row, k in enumerate(live):
                observation, reward, terminated, truncated, _ = self.envs[k].step(actions[row])
                observations[k] = torch.as_tensor(observation)
                returns[k] += reward
                for name, value in (("observations", states[row]), ("draws", draws[row]),
                                    ("log_probs", log_probs[row]), ("values", values[row]),
                                    ("rewards", float(reward)), ("terminated", float(terminated)),
                                    ("truncated", float(truncated))):
                    columns[k][name].append(torch.as_tensor(value, device=self.device))
                if terminated or truncated:
                    length = len(columns[k]["rewards"])
                    self.total_time_step += length
                    run.count_steps(length)
                    run.end_episode(float(returns[k]), length)
                else:
                    still_live.append(k)
            live = still_live
        with torch.no_grad():  # V(s') is the next row's V(s); after an episode's last step, its last state's
            last_values = self.actor_critic.value(torch.stack(observations).to(self.device))
        for k, column in enumerate(columns):
            column["next_values"] = [*column["values"][1:], last_values[k]]
        return Rollout(**{name: torch.stack([value for column in columns for value in column[name]]).unsqueeze(1)
                          for name in ROLLOUT_FIELDS})


def cartpole_envs(n_envs: int) -> gym.vector.SyncVectorEnv:
    """``n_envs`` CartPoles that reset in the step an episode ends, as :class:`PPO` needs."""
    return gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1") for _ in range(n_envs)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def carracing_envs(n_envs: int, **carracing_kwargs) -> list[gym.Env]:
    """``n_envs`` of notebook 05's CarRacing, each ``make_carracing(**carracing_kwargs)``."""
    from rl_course.envs import make_carracing  # Box2D and OpenCV, which CartPole's PPO need not load
    return [make_carracing(**carracing_kwargs) for _ in range(n_envs)]


def build_ppo_agent(entry: dict, seed: int, device=None) -> EpisodicPPO:
    """The agent of a ``"ppo"`` registry entry: its environments (training's reward), tracks and settings; an
    entry's ``anneal_lr`` lowers the learning rate to 0 over its ``steps``."""
    from rl_course import pretrained  # the environments' makers, which CartPole's PPO need not load
    h = dict(entry["hyperparameters"])
    envs = [pretrained.make_env(entry, **entry.get("train_env_kwargs", {})) for _ in range(h.pop("n_envs"))]
    h["hidden"] = tuple(h["hidden"])
    if h.pop("anneal_lr", False):
        h["anneal_lr_over"] = entry["steps"]
    return EpisodicPPO(envs, seed, first_track=TRACKS_PER_SEED * (seed + 1), device=device, **h)
