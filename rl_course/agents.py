"""Agents: the one training machinery every algorithm's run goes through, and the shapes of the agents built on it.

An algorithm brings its experience and its learning; :class:`Agent` brings the rest. ``Agent.train`` runs
the loop: it calls the algorithm's :meth:`Agent.advance` (one environment step and, when due, one learning
step for an agent with a replay memory; one rollout and its update for PPO) until the run has its steps,
and around it keeps the clock, evaluates on a schedule, saves snapshots, logs the metrics and writes
checkpoints that refuse a changed hyperparameter and roll back a half-read file (:class:`TrainingRun`).

A notebook subclasses a base agent with a replay memory (:class:`ReplayAgent`) and overrides only the algorithm:

    decide_agent_actions(observation, exploring) -> action   the observation as a tensor on the agent's device
    update_behavior_network() -> {"loss": ...}      one gradient step from the replay buffer
    update_target_network()                         how the target networks follow (optional)

Episode ``i`` of its training is reset with seed ``seed + i`` and checkpoints are written at episode ends,
so a resumed run continues exactly as the uninterrupted one would have.
"""

from __future__ import annotations

import copy
import functools
import math
import random
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from rl_course.buffers import ReplayMemory
from rl_course.devices import default_device
from rl_course.evaluation import Evaluation, evaluate
from rl_course.files import CheckpointMismatchError, DamagedFileError, atomic_write, read_torch_file
from rl_course.lessons.dqn_cartpole import soft_update
from rl_course.metrics import MetricsLog
from rl_course.network_blocks import one_learning_step

if TYPE_CHECKING:
    from rl_course.noise import GaussianNoise, OrnsteinUhlenbeckNoise

CHECKPOINT_FORMAT = 4


def _to_saveable(value):
    """NumPy arrays -> tensors, recursively: ``torch.load(weights_only=True)`` accepts tensors, not arrays."""
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, dict):
        return {k: _to_saveable(v) for k, v in value.items()}
    return value


def _from_saved(value):
    if isinstance(value, torch.Tensor):
        return value.numpy()
    if isinstance(value, dict):
        return {k: _from_saved(v) for k, v in value.items()}
    return value


class Agent(ABC):
    """The machinery around an algorithm. Subclasses fill ``self.networks`` and ``self.optimizers``
    (name -> object) and write :meth:`advance` and :meth:`greedy_policy`.

    ``HYPERPARAMETERS`` name the settings a checkpoint keeps: a run resumed with other values is refused.
    ``COUNTERS`` name the counts a checkpoint keeps besides. ``lr_at(step)``, where an agent has one, sets
    every optimiser's learning rate from the step count before each learning step (a schedule of
    :mod:`rl_course.schedules`); a resumed run needs nothing more to follow it.
    """

    HYPERPARAMETERS: tuple[str, ...] = ("seed",)
    COUNTERS: tuple[str, ...] = ("total_time_step", "episode", "train_seconds", "eval_seconds")
    loss_log_every = 100  # agent steps between two logged rows of losses, each the mean of the learning steps between
    lr_at: Callable[[int], float] | dict[str, Callable[[int], float]] | None = None

    def __init__(self, seed: int, device: str | torch.device | None = None, metrics: MetricsLog | None = None):
        """
        Args:
            seed: seeds the agent's own random streams (``self.rng`` and those of its subclass).
            device: where the networks live (default: :func:`rl_course.default_device`).
            metrics: where the run logs (default: a fresh in-memory :class:`MetricsLog`).
        """
        self.seed = int(seed)
        self.device = torch.device(device) if device is not None else default_device()
        self.metrics = metrics if metrics is not None else MetricsLog()
        self.rng = np.random.default_rng(seed)
        self.networks: dict[str, nn.Module] = {}
        self.optimizers: dict[str, torch.optim.Optimizer] = {}
        self.total_time_step = 0  # agent steps, over every environment the agent plays
        self.episode = 0  # training episodes finished
        self.pending_losses: dict[str, tuple[float, int]] = {}  # loss -> (sum, count) since its last logged row
        self.train_seconds = 0.0  # wall time spent training, evaluations excluded
        self.eval_seconds = 0.0  # wall time spent in the periodic evaluations

    # ------------------------------------------------------------- the algorithm (override)
    @abstractmethod
    def advance(self, run: TrainingRun) -> bool:
        """Play and learn one unit of the algorithm's experience, counting its steps in ``total_time_step`` and
        telling ``run`` of its episodes and losses; True where a checkpoint written now resumes exactly."""

    @abstractmethod
    def greedy_policy(self) -> Callable:
        """``observation -> action`` without exploration, for one environment: what evaluations drive."""

    def start_training(self) -> None:  # noqa: B027  (an optional hook: by default a no-op)
        """Called as each :meth:`train` begins, on a fresh agent or one just loaded from a checkpoint."""

    def end_training(self, run: TrainingRun) -> None:  # noqa: B027  (an optional hook: by default a no-op)
        """Called as each :meth:`train` ends, before its last checkpoint."""

    def random_generators(self) -> dict[str, np.random.Generator]:
        """Every NumPy generator a checkpoint must save; subclasses add theirs (e.g. exploration noise)."""
        return {"agent": self.rng}

    def torch_generators(self) -> dict[str, torch.Generator]:
        """Every torch generator of the agent's own a checkpoint must save (PPO's draws)."""
        return {}

    def follow_lr_schedule(self) -> None:
        """Set each optimiser's learning rate to ``lr_at(total_time_step)``, where the agent has a schedule
        (one for every optimiser, or a dict of one per optimiser's name: TD3's actor and critics differ)."""
        if self.lr_at is None:
            return
        for name, optimizer in self.optimizers.items():
            schedule = self.lr_at[name] if isinstance(self.lr_at, dict) else self.lr_at
            for group in optimizer.param_groups:
                group["lr"] = schedule(self.total_time_step)

    # ------------------------------------------------------------- the loop
    def train(self, total_steps: int, *, eval_every: int = 0, eval_seeds: Sequence[int] = (),
              eval_env: gym.Env | None = None, checkpoint_path: str | Path | None = None, checkpoint_every: int = 0,
              snapshot_dir: str | Path | None = None, snapshot_names: Sequence[str] | None = None,
              progress: bool = True) -> MetricsLog:
        """Train until ``total_steps`` agent steps (counting those of earlier, resumed runs): a second call
        continues the run where the first stopped.

        Args:
            total_steps: where to stop, in agent steps since the run began.
            eval_every: evaluate the greedy policy each time the step count passes a multiple of it (0: never).
            eval_seeds: one evaluation episode per seed.
            eval_env: the environment to evaluate in, a copy of the training one.
            checkpoint_path: where to write checkpoints; resuming from one continues exactly as this run goes on.
            checkpoint_every: a checkpoint at the first point that resumes exactly (an episode's end, a
                rollout's) after every so many steps, and at the end.
            snapshot_dir: save the weights after every evaluation, as ``step{N}.pt``, to choose from afterwards
                (the policy before a late collapse, say), as :mod:`rl_course.pretrained` does.
            snapshot_names: the networks a snapshot keeps (default: every network).
            progress: show a progress bar.
        """
        if eval_every and (not eval_seeds or eval_env is None):
            raise ValueError("eval_every needs eval_seeds and an eval_env (a separate copy of the environment: "
                             "evaluating on the training env would cut its episode short)")
        run = TrainingRun(self, total_steps, eval_every, eval_seeds, eval_env, checkpoint_path, checkpoint_every,
                          snapshot_dir, snapshot_names, progress)
        self.start_training()
        while self.total_time_step < total_steps:
            before = self.total_time_step
            resumable = self.advance(run)
            run.log_losses_when_due(before)
            run.evaluate_when_due(before)
            if resumable:
                run.checkpoint_when_due()
        self.end_training(run)
        run.finish()
        return self.metrics

    def evaluate(self, seeds: Sequence[int], env: gym.Env) -> Evaluation:
        """The greedy policy, one episode per seed on ``env``.

        The random generators are put back as they were: a greedy action may still roll its die, but
        training's streams go on as if no evaluation had happened, so how often a run evaluates cannot
        change what it learns.
        """
        policy = self.greedy_policy()
        generator_states = [(rng, rng.bit_generator.state) for rng in self.random_generators().values()]
        for network in self.networks.values():
            network.eval()
        try:
            return evaluate(env, policy, seeds)
        finally:
            for network in self.networks.values():
                network.train()
            for rng, state in generator_states:
                rng.bit_generator.state = state

    # ------------------------------------------------------------- weights and checkpoints
    def save(self, path: str | Path, names: Sequence[str] | None = None) -> None:
        """Write the weights of ``names`` (default: every network), atomically, each under its own name."""
        names = list(self.networks) if names is None else list(names)
        unknown = [n for n in names if n not in self.networks]
        if unknown:
            raise KeyError(f"no network named {unknown}; this agent has {sorted(self.networks)}")
        weights = {"agent": type(self).__name__, "networks": {n: self.networks[n].state_dict() for n in names}}
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        atomic_write(Path(path), lambda temporary: torch.save(weights, temporary))

    def load(self, path: str | Path) -> None:
        """Load weights written by :meth:`save`: each network from the entry of its own name."""
        saved = read_torch_file(path, self.device, "weights file", "save the weights again")
        if not isinstance(saved.get("networks"), dict):
            raise DamagedFileError(f"{path} holds no networks' weights; load a file written by Agent.save")
        self._load_networks(saved["networks"], str(path), require_all=False)

    def _load_networks(self, states: dict, where: str, require_all: bool) -> None:
        unknown = sorted(set(states) - set(self.networks))
        missing = sorted(set(self.networks) - set(states)) if require_all else []
        if unknown or missing:
            raise KeyError(f"{where} holds weights of {sorted(states)}; this agent has {sorted(self.networks)}")
        for name, network_state in states.items():
            try:
                self.networks[name].load_state_dict(network_state)
            except RuntimeError as error:  # torch lists the missing, unexpected and mis-sized keys
                raise ValueError(f"the weights of {name!r} in {where} do not fit this agent's {name!r} "
                                 f"(another architecture?):\n{error}") from None

    def resumable_state(self) -> dict:
        """Everything to resume: networks, optimisers, counters, metrics, every random generator; subclasses
        add theirs (a replay memory, an exploration's state).

        The values are the agent's own (not copies): write them out, or copy them, before training on.
        """
        return {
            "format": CHECKPOINT_FORMAT, "agent": type(self).__name__,
            "networks": {n: m.state_dict() for n, m in self.networks.items()},
            "optimizers": {n: o.state_dict() for n, o in self.optimizers.items()},
            "hyperparameters": {name: getattr(self, name) for name in self.HYPERPARAMETERS},
            "counters": {name: getattr(self, name) for name in self.COUNTERS},
            "metrics": {name: list(rows) for name, rows in self.metrics.history.items()},
            "pending_losses": {name: list(pair) for name, pair in self.pending_losses.items()},
            "generators": {n: g.bit_generator.state for n, g in self.random_generators().items()},
            "torch_generators": {n: g.get_state() for n, g in self.torch_generators().items()},
            "torch_rng": torch.get_rng_state(), "numpy_rng": np.random.get_state(legacy=False),
            "python_rng": random.getstate(),
        }

    def save_checkpoint(self, path: str | Path) -> None:
        """Write :meth:`resumable_state` to ``path``, atomically and durably."""
        state = _to_saveable(self.resumable_state())
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        atomic_write(Path(path), lambda temporary: torch.save(state, temporary))

    def load_checkpoint(self, path: str | Path) -> None:
        """Restore a checkpoint of an agent built the same way; ``train`` then continues the run.

        A checkpoint that cannot be read, or does not fit this agent, raises with one line naming the
        file, and leaves the agent as it was.
        """
        state = read_torch_file(path, self.device, "checkpoint", "delete it to start the run afresh")
        if state.get("format") != CHECKPOINT_FORMAT or state.get("agent") != type(self).__name__:
            raise CheckpointMismatchError(f"{path} is a checkpoint of {state.get('agent')!r} "
                                          f"(format {state.get('format')}), not of this {type(self).__name__} "
                                          f"(format {CHECKPOINT_FORMAT})")
        missing = sorted(set(self.resumable_state()) - set(state))
        if missing:
            raise DamagedFileError(f"{path} lacks {', '.join(missing)}; delete it to start the run afresh")
        before = self.state_to_roll_back()
        try:
            self._restore(state, str(path))
        except BaseException:
            self._restore(before, "the state before loading")
            raise

    def resume(self, checkpoint: str | Path | None) -> str:
        """Continue the run saved at ``checkpoint`` where that file exists (a run stopped part-way, in any
        session), so that ``train`` goes on from its step; returns the line to print, saying which it was."""
        if checkpoint is not None and Path(checkpoint).exists():
            self.load_checkpoint(checkpoint)
            return f"continuing the run from step {self.total_time_step:,} (delete {checkpoint} to start afresh)"
        if checkpoint is not None:
            return f"a new run from step 0, checkpointed to {checkpoint}: running the cell again continues it"
        return "a new run from step 0; running the cell again starts another (the homework budget continues one)"

    def state_to_roll_back(self) -> dict:
        """A copy of :meth:`resumable_state` that a failed load puts back."""
        return copy.deepcopy(self.resumable_state())

    def _restore(self, state: dict, where: str) -> None:
        differences = [f"{name} {saved!r} there, {getattr(self, name)!r} here"
                       for name, saved in state["hyperparameters"].items() if saved != getattr(self, name)]
        if differences:
            raise CheckpointMismatchError(f"{where} was trained with other hyperparameters: {'; '.join(differences)}; "
                                          "build the agent as the saved run did, or start the run afresh")
        self._load_networks(state["networks"], where, require_all=True)
        unknown = sorted(set(state["optimizers"]) ^ set(self.optimizers))
        if unknown:
            raise KeyError(f"{where} holds optimisers {sorted(state['optimizers'])}; this agent has "
                           f"{sorted(self.optimizers)}")
        for name, optimizer_state in state["optimizers"].items():
            self.optimizers[name].load_state_dict(optimizer_state)
        for name in self.COUNTERS:
            setattr(self, name, state["counters"][name])
        self.metrics.restore({name: [tuple(row) for row in rows] for name, rows in state["metrics"].items()})
        self.pending_losses = {name: (float(total), int(count))
                               for name, (total, count) in state["pending_losses"].items()}
        for name, generator in self.random_generators().items():
            generator.bit_generator.state = state["generators"][name]
        for name, generator in self.torch_generators().items():
            generator.set_state(state["torch_generators"][name].cpu())
        torch.set_rng_state(state["torch_rng"].cpu())
        np.random.set_state(_from_saved(state["numpy_rng"]))
        random.setstate(tuple(state["python_rng"]))


class ReplayAgent(Agent):
    """An agent that learns off-policy from a replay memory, one environment step at a time (DQN, DDPG, TD3).

    Each :meth:`advance`: act, step the environment, store the transition, learn when due; at an episode's
    end, log it, and start the next one at the next step (after a checkpoint, when one is due). At a
    run's end an episode still in progress counts as truncated.
    """

    gamma: float  # the discount of the agents that bootstrap
    n_step: int = 1  # the rewards a sample of their memory sums

    def __init__(self, env: gym.Env, replay_buffer: ReplayMemory, seed: int, device: str | torch.device | None = None,
                 metrics: MetricsLog | None = None):
        """
        Args:
            env: the training environment (gymnasium API); its episode i is reset with seed ``seed + i``.
            replay_buffer: the memory the loop stores transitions in and the learning steps sample from.
            seed: seeds the mini-batch sampling, the warm-up's random actions and the episodes.
            device, metrics: as for :class:`Agent`.
        """
        super().__init__(seed, device, metrics)
        self.env, self.replay_buffer = env, replay_buffer
        env.action_space.seed(seed)  # warm-up actions
        self.warmup_steps, self.update_every = 0, 1
        self.observation = None  # the current episode's, None between episodes
        self.episode_return, self.episode_length = 0.0, 0

    @abstractmethod
    def decide_agent_actions(self, observation, exploring: bool):
        """The action for one observation (a tensor on ``self.device``); ``exploring`` adds the exploration of
        training."""

    @abstractmethod
    def update_behavior_network(self) -> dict[str, float]:
        """One learning step on a mini-batch from ``self.replay_buffer``; returns metrics to log."""

    def update_target_network(self) -> None:
        """Move the target networks after a learning step; agents without targets keep this no-op."""

    def begin_episode(self) -> None:
        """Called at every episode start of training; agents whose exploration has a memory reset it here."""

    def random_generators(self) -> dict[str, np.random.Generator]:
        return {**super().random_generators(), "action_space": self.env.action_space.np_random}

    @property
    def bootstrap_discount(self) -> float:
        """gamma^n: what a target multiplies the bootstrapped value by, n steps on.

        A memory of n-step transitions (``n_step``) has already summed the n rewards in between.
        """
        return self.gamma ** self.n_step

    def on_device(self, observation) -> torch.Tensor:
        """The environment's observation as a tensor on the agent's device, as ``decide_agent_actions`` gets it
        (on the CPU it shares the array's memory; the replay buffer keeps the array itself)."""
        return torch.as_tensor(observation, device=self.device)

    def update(self) -> dict[str, float]:
        self.follow_lr_schedule()
        metrics = self.update_behavior_network()
        self.update_target_network()
        return metrics

    # ------------------------------------------------------------- the loop's steps
    def train(self, total_steps: int, warmup_steps: int = 0, update_every: int = 1, **run_options) -> MetricsLog:
        """:meth:`Agent.train`, with the replay agent's own two settings.

        Args:
            warmup_steps: the first actions are uniformly random, and nothing is learnt before them.
            update_every: environment steps per learning step.
            run_options: :meth:`Agent.train`'s (``eval_every``, ``checkpoint_path``, ...).
        """
        self.warmup_steps, self.update_every = warmup_steps, update_every
        return super().train(total_steps, **run_options)

    def start_training(self) -> None:
        self.observation, self.episode_return, self.episode_length = None, 0.0, 0

    def advance(self, run: TrainingRun) -> bool:
        """One environment step, and a learning step when one is due; True at an episode's end."""
        if self.observation is None:
            self.observation = self.start_episode()
        action = self.act(self.observation, at_random=self.total_time_step < self.warmup_steps)
        next_observation, reward, terminated, truncated, _ = self.env.step(action)
        self.replay_buffer.add(self.observation, action, reward, next_observation, terminated, truncated)
        self.observation = next_observation  # the step that is easy to forget
        self.total_time_step += 1
        self.episode_return, self.episode_length = self.episode_return + float(reward), self.episode_length + 1
        run.count_steps(1)
        if self.total_time_step > self.warmup_steps and self.total_time_step % self.update_every == 0:
            run.add_losses(self.update())
        if not (terminated or truncated):
            return False
        self._end_episode(run)
        return True

    def _end_episode(self, run: TrainingRun) -> None:
        run.end_episode(self.episode_return, self.episode_length)
        self.observation, self.episode_return, self.episode_length = None, 0.0, 0

    def end_training(self, run: TrainingRun) -> None:
        """An episode in progress ends here (truncated), so the next run starts a fresh one."""
        if self.episode_length:
            self.replay_buffer.truncate_last_episode()
            self._end_episode(run)

    def start_episode(self):
        """Reset the training environment for the next episode (seed ``seed + episode``); its first observation."""
        observation, _ = self.env.reset(seed=self.seed + self.episode)
        self.begin_episode()
        return observation

    def act(self, observation, at_random: bool):
        """The action of a training step: uniformly random during the warm-up, else the exploring policy's."""
        if at_random:
            return self.env.action_space.sample()
        with torch.no_grad():
            return self.decide_agent_actions(self.on_device(observation), exploring=True)

    def greedy_policy(self):
        def policy(observation):
            with torch.no_grad():
                return self.decide_agent_actions(self.on_device(observation), exploring=False)
        return policy

    def evaluate(self, seeds: Sequence[int], env: gym.Env | None = None) -> Evaluation:
        """:meth:`Agent.evaluate`, on ``env`` (default the training env's copy)."""
        return super().evaluate(seeds, env if env is not None else self.env)

    # ------------------------------------------------------------- what its checkpoints add
    def exploration_state(self) -> dict:
        """What a checkpoint must keep of the exploration besides its random generators (an OU noise's x)."""
        return {}

    def load_exploration_state(self, state: dict) -> None:
        """Restore what :meth:`exploration_state` returned."""

    def resumable_state(self) -> dict:
        return {**super().resumable_state(), "replay_buffer": self.replay_buffer.state_dict(),
                "exploration": self.exploration_state()}

    def state_to_roll_back(self) -> dict:
        state = dict(self.resumable_state())
        memory = state.pop("replay_buffer")  # loading replaces its arrays, never writes into them: no copy needed
        return {**copy.deepcopy(state), "replay_buffer": memory}

    def _restore(self, state: dict, where: str) -> None:
        super()._restore(state, where)
        self.replay_buffer.load_state_dict(_from_saved(state["replay_buffer"]))
        self.load_exploration_state(_from_saved(state["exploration"]))


def parameters_not_in(network: nn.Module, *others: nn.Module) -> list[nn.Parameter]:
    """``network``'s parameters that none of ``others`` holds: an actor that reads a critic's encoder
    leaves that encoder to the critic's optimiser."""
    held = {id(parameter) for other in others for parameter in other.parameters()}
    return [parameter for parameter in network.parameters() if id(parameter) not in held]


def frozen_copy(network: nn.Module, *others: nn.Module):
    """A target network: a copy of ``network`` that the optimiser never touches.

    With ``others``, copies of all of them, made together: a part they share (an actor that reads
    a critic's encoder) is shared by the copies too, and is one module to soft-update, not two.
    """
    targets = copy.deepcopy((network, *others))
    for target in targets:
        for parameter in target.parameters():
            parameter.requires_grad_(False)
    return targets if others else targets[0]


class TrainingRun:
    """The bookkeeping of one call of :meth:`Agent.train`: the clock, the progress bar, the episodes' and the
    losses' rows, evaluations with their snapshots, and checkpoints.

    Training time and evaluation time are counted apart (``agent.train_seconds``, ``agent.eval_seconds``),
    and the clock is read before a checkpoint is written, so a run resumed from it loses no time. A schedule
    ("every N steps") is met when the step count passes a multiple of N, whether an agent's steps come one at
    a time or a rollout at a time.
    """

    def __init__(self, agent: Agent, total_steps: int, eval_every: int, eval_seeds: Sequence[int],
                 eval_env: gym.Env | None, checkpoint_path: str | Path | None, checkpoint_every: int,
                 snapshot_dir: str | Path | None, snapshot_names: Sequence[str] | None, progress: bool):
        self.agent, self.eval_every, self.eval_seeds, self.eval_env = agent, eval_every, eval_seeds, eval_env
        self.checkpoint_path, self.checkpoint_every = checkpoint_path, checkpoint_every
        self.snapshot_dir, self.snapshot_names = snapshot_dir, snapshot_names
        self.bar = tqdm(total=total_steps, initial=agent.total_time_step, disable=not progress, unit="step",
                        mininterval=0.1 if sys.stderr.isatty() else 60)  # a log file gets a line a minute
        self.live = None  # in a notebook, the evaluations drawn as they arrive, beside the bar
        if progress and eval_every:
            from rl_course import plotting  # matplotlib, loaded where a run draws
            if plotting.in_notebook():
                self.live = plotting.LiveEvaluations(f"{type(agent).__name__}: evaluations so far")
        self.last_checkpoint = agent.total_time_step
        self.started = time.perf_counter()

    @staticmethod
    def passed_multiple(before: int, now: int, every: int) -> bool:
        """Whether the step count, from ``before`` to ``now``, passed (or reached) a multiple of ``every``."""
        return bool(every) and now // every > before // every

    def count_steps(self, steps: int) -> None:
        self.bar.update(steps)

    def add_losses(self, losses: dict[str, float]) -> None:
        """Count one learning step's losses towards the mean that the next logged row holds."""
        for name, value in losses.items():
            total, count = self.agent.pending_losses.get(name, (0.0, 0))
            self.agent.pending_losses[name] = (total + value, count + 1)

    def log_losses_when_due(self, before: int) -> None:
        """Every ``agent.loss_log_every`` steps, however often it learns: each loss's mean since its last row."""
        agent = self.agent
        if self.passed_multiple(before, agent.total_time_step, agent.loss_log_every) and agent.pending_losses:
            agent.metrics.log(agent.total_time_step, **{name: total / count
                                                        for name, (total, count) in agent.pending_losses.items()})
            agent.pending_losses = {}

    def end_episode(self, episode_return: float, episode_length: int) -> None:
        """Log a finished training episode and count it."""
        agent = self.agent
        agent.metrics.log(agent.total_time_step, episode_return=episode_return, episode_length=episode_length)
        agent.episode += 1
        self.bar.set_postfix(episode=agent.episode, ret=f"{episode_return:.1f}", refresh=False)

    def count_training(self) -> float:
        """Add the wall time since the clock last started to ``train_seconds``; return now."""
        now = time.perf_counter()
        self.agent.train_seconds += now - self.started
        return now

    def evaluate_when_due(self, before: int) -> None:
        """Every ``eval_every`` steps: the greedy policy on ``eval_seeds``, logged, and a snapshot."""
        agent = self.agent
        if not self.passed_multiple(before, agent.total_time_step, self.eval_every):
            return
        evaluation_started = self.count_training()
        result = agent.evaluate(self.eval_seeds, self.eval_env)
        agent.metrics.log(agent.total_time_step, eval_return=result.mean, eval_episodes=len(self.eval_seeds),
                          train_seconds=agent.train_seconds)
        if self.live is not None:
            self.live.update(*agent.metrics.series("eval_return"))
        if self.snapshot_dir is not None:
            agent.save(Path(self.snapshot_dir) / f"step{agent.total_time_step}.pt", self.snapshot_names)
        self.started = time.perf_counter()
        agent.eval_seconds += self.started - evaluation_started

    def checkpoint_when_due(self) -> None:
        """At a point that resumes exactly: a checkpoint, once ``checkpoint_every`` steps have passed since the last."""
        agent = self.agent
        if (self.checkpoint_path and self.checkpoint_every
                and agent.total_time_step - self.last_checkpoint >= self.checkpoint_every):
            self.started = self.count_training()  # so a run resumed from it loses none
            agent.save_checkpoint(self.checkpoint_path)
            self.last_checkpoint = agent.total_time_step

    def finish(self) -> None:
        """Stop the clock, close the bar, and write the last checkpoint."""
        self.count_training()
        self.bar.close()
        if self.checkpoint_path:
            self.agent.save_checkpoint(self.checkpoint_path)


class DQNBaseAgent(ReplayAgent):
    """DQN's shape (Mnih et al. 2015): ``q_net``, its ``target_q_net``, one Adam optimiser.

    Subclasses sync the target network with ``q_net`` every ``target_update_every``
    environment steps (a multiple of ``train``'s ``update_every``) in ``update_target_network``,
    or, given ``tau``, move it by Polyak averaging after every learning step.
    ``epsilon_at(step)`` is the exploration rate at an environment step; ``lr_at(step)``, if
    given, the learning rate (an annealed one), else ``lr`` throughout. ``adam_eps`` is the
    constant under Adam's square root: where gradients are tiny (early in Pong, when almost no
    point has been scored yet) the default 1e-8 turns gradient noise into full-size steps, which
    can push every filter of the first convolution below zero for good (dead ReLUs); 1.5e-4, as in
    Rainbow (Hessel et al. 2018), damps those steps.
    Subclasses write ``decide_agent_actions`` and ``update_behavior_network``.
    """

    HYPERPARAMETERS = ("seed", "gamma", "n_step", "batch_size", "target_update_every", "tau", "max_grad_norm")

    def __init__(self, env: gym.Env, replay_buffer: ReplayMemory, q_net: nn.Module, seed: int, *,
                 epsilon_at: Callable[[int], float], gamma: float = 0.99, n_step: int = 1, lr: float = 1e-4,
                 lr_at: Callable[[int], float] | None = None, batch_size: int = 32, target_update_every: int = 1000,
                 tau: float | None = None, max_grad_norm: float = 10.0, adam_eps: float = 1e-8,
                 device: str | torch.device | None = None, metrics: MetricsLog | None = None):
        """
        Args:
            env, replay_buffer, seed, device, metrics: as for :class:`ReplayAgent`.
            q_net: observations ``(batch, *obs_shape)`` -> Q-values ``(batch, n_actions)``; its target is a copy.
            epsilon_at: environment step -> the exploration rate.
            gamma: the discount; n_step: the rewards a sample of the memory sums (its target discounts by gamma^n).
            lr, lr_at: Adam's learning rate, or step -> the learning rate (an annealed one).
            batch_size: transitions per learning step.
            target_update_every: the hard sync's period in environment steps (a multiple of ``train``'s
                ``update_every``); tau: Polyak averaging's rate instead, in (0, 1].
            max_grad_norm: the gradient's norm is clipped to it; adam_eps: the constant under Adam's square root.
        """
        super().__init__(env, replay_buffer, seed, device, metrics)
        if tau is not None and not 0 < tau <= 1:
            raise ValueError(f"tau is the target's share of the online weights per step: in (0, 1], got {tau}")
        self.epsilon_at, self.lr_at, self.batch_size = epsilon_at, lr_at, batch_size
        self.gamma, self.n_step = gamma, n_step
        self.target_update_every, self.tau, self.max_grad_norm = target_update_every, tau, max_grad_norm
        self.q_net = q_net.to(self.device)
        self.target_q_net = frozen_copy(self.q_net)
        # fused Adam: one kernel per step for all tensors, where a small network's step is mostly per-kernel overhead
        self.optimizer = torch.optim.Adam(self.q_net.parameters(), lr=lr, eps=adam_eps, fused=True)
        self.networks = {"q_net": self.q_net, "target_q_net": self.target_q_net}
        self.optimizers = {"q_net": self.optimizer}

    def train(self, total_steps: int, warmup_steps: int = 0, update_every: int = 1, **kwargs) -> MetricsLog:
        if self.tau is None and self.target_update_every % update_every:
            raise ValueError(f"target_update_every={self.target_update_every} is not a multiple of "
                             f"update_every={update_every}: the target syncs on learning steps only, so it would "
                             f"sync every {math.lcm(self.target_update_every, update_every)} steps; make it a multiple")
        return super().train(total_steps, warmup_steps, update_every, **kwargs)




class DeterministicActorAgent(ReplayAgent):
    """An actor that acts deterministically and explores by the noise ``self.noise`` adds (DDPG, TD3).

    The noise's generator, its reset at each episode start and its state go into checkpoints with it.
    """

    noise: GaussianNoise | OrnsteinUhlenbeckNoise
    noise_schedule: Callable[[int], float] | None = None  # step -> sigma, set at each episode's start

    def random_generators(self):
        return {**super().random_generators(), "noise": self.noise.rng}

    def begin_episode(self) -> None:
        self.noise.reset()  # an OU process starts each episode at mu, not where the last one left it
        if self.noise_schedule is not None:  # from the step count alone, so a resumed run sets what it would have
            self.noise.set_sigma(self.noise_schedule(self.total_time_step))

    def exploration_state(self) -> dict:
        return self.noise.state_dict()

    def load_exploration_state(self, state: dict) -> None:
        self.noise.load_state_dict(state)


class DDPGBaseAgent(DeterministicActorAgent):
    """DDPG's shape (Lillicrap et al. 2015): actor, critic, their targets, exploration noise.

    Subclasses move the targets by soft updates of rate ``tau`` in ``update_target_network``.
    """

    HYPERPARAMETERS = ("seed", "gamma", "tau", "batch_size")

    def __init__(self, env: gym.Env, replay_buffer: ReplayMemory, actor: nn.Module, critic: nn.Module,
                 noise: GaussianNoise | OrnsteinUhlenbeckNoise, seed: int, *, gamma: float = 0.99, tau: float = 0.005,
                 lr_actor: float = 1e-4, lr_critic: float = 1e-3, batch_size: int = 256,
                 device: str | torch.device | None = None, metrics: MetricsLog | None = None):
        """
        Args:
            env, replay_buffer, seed, device, metrics: as for :class:`ReplayAgent`.
            actor: observations ``(batch, obs_dim)`` -> actions ``(batch, action_dim)`` within the bounds.
            critic: observations and actions -> Q-values ``(batch,)``.
            noise: the exploration noise added to the actor's actions in training.
            gamma: the discount; tau: the soft updates' rate; lr_actor, lr_critic: the two Adams' learning rates.
            batch_size: transitions per learning step.
        """
        super().__init__(env, replay_buffer, seed, device, metrics)
        self.noise, self.gamma, self.tau, self.batch_size = noise, gamma, tau, batch_size
        self.actor, self.critic = actor.to(self.device), critic.to(self.device)
        self.target_actor, self.target_critic = frozen_copy(self.actor), frozen_copy(self.critic)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=lr_actor)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=lr_critic)
        self.networks = {"actor": self.actor, "critic": self.critic,
                         "target_actor": self.target_actor, "target_critic": self.target_critic}
        self.optimizers = {"actor": self.actor_opt, "critic": self.critic_opt}




class TD3BaseAgent(DeterministicActorAgent):
    """TD3's shape (Fujimoto et al. 2018), with the names of the course's TD3 lab.

    ``actor_net``, twin critics ``critic_net1`` / ``critic_net2``, a target of
    each, optimisers ``actor_opt``, ``critic_opt1``, ``critic_opt2``. The
    targets follow by soft updates every ``policy_delay`` steps (the delayed
    policy update); ``update_behavior_network`` updates the critics every call
    and the actor only when ``self.total_time_step % self.policy_delay == 0``.
    The ablations' switches: ``twin_q=False`` (the target from target critic 1 alone, only critic 1
    learns) and ``target_smoothing=False`` (the target action without noise).
    ``saturation_penalty`` weighs ``networks.tanh_saturation`` in the actor's loss (0: plain TD3).
    ``noise_schedule(step)``, if given, sets the exploration noise's sigma at each episode's start.
    """

    HYPERPARAMETERS = ("seed", "gamma", "n_step", "tau", "batch_size", "policy_delay", "target_noise", "noise_clip",
                       "saturation_penalty", "twin_q", "target_smoothing", "critic_weight_decay")

    def __init__(self, env: gym.Env, replay_buffer: ReplayMemory, actor: nn.Module, critic1: nn.Module,
                 critic2: nn.Module, noise: GaussianNoise, seed: int, *, gamma: float = 0.99, n_step: int = 1,
                 tau: float = 0.005, lr_actor: float = 3e-4,
                 lr_critic: float = 3e-4, batch_size: int = 256, policy_delay: int = 2, target_noise: float = 0.2,
                 noise_clip: float = 0.5, saturation_penalty: float = 0.0, twin_q: bool = True,
                 target_smoothing: bool = True, noise_schedule: Callable[[int], float] | None = None,
                 lr_at: dict[str, Callable[[int], float]] | None = None, critic_weight_decay: float = 0.0,
                 device: str | torch.device | None = None, metrics: MetricsLog | None = None):
        """
        Args:
            env, replay_buffer, seed, device, metrics: as for :class:`ReplayAgent`.
            actor, critic1, critic2: as for :class:`DDPGBaseAgent`, two critics initialised apart.
            noise: the exploration noise; noise_schedule: step -> its sigma, set at each episode's start.
            gamma, tau, lr_actor, lr_critic, batch_size: as for :class:`DDPGBaseAgent`.
            n_step: the rewards a sample of the memory sums (its target discounts by ``bootstrap_discount``).
            policy_delay: critic steps per actor step (and per soft update of the targets).
            target_noise, noise_clip: the target policy smoothing's Gaussian sigma and its clip.
            saturation_penalty: the weight of ``networks.tanh_saturation`` in the actor's loss (0: plain TD3).
            twin_q, target_smoothing: False turns that trick off, for the ablations.
            lr_at: optimiser name -> (step -> its learning rate), a decay of each; None keeps them constant.
            critic_weight_decay: AdamW's decoupled weight decay on the critics' weights (0: Adam's plain step).
        """
        if saturation_penalty < 0:
            raise ValueError("saturation_penalty is a weight on the actor's loss, at least 0; got "
                             f"{saturation_penalty}")
        super().__init__(env, replay_buffer, seed, device, metrics)
        self.noise, self.gamma, self.n_step, self.tau, self.batch_size = noise, gamma, n_step, tau, batch_size
        self.policy_delay, self.target_noise, self.noise_clip = policy_delay, target_noise, noise_clip
        self.saturation_penalty, self.noise_schedule = saturation_penalty, noise_schedule
        self.twin_q, self.target_smoothing, self.critic_weight_decay = twin_q, target_smoothing, critic_weight_decay
        self.actor_net = actor.to(self.device)
        self.critic_net1, self.critic_net2 = critic1.to(self.device), critic2.to(self.device)
        # copied together: a pixel actor on critic 1's encoder gets target critic 1's as its target's encoder
        self.target_actor_net, self.target_critic_net1, self.target_critic_net2 = frozen_copy(
            self.actor_net, self.critic_net1, self.critic_net2)
        # fused Adam: one kernel per step for all tensors; three optimisers step in every TD3 update
        self.actor_opt = torch.optim.Adam(parameters_not_in(self.actor_net, self.critic_net1, self.critic_net2),
                                          lr=lr_actor, fused=True)
        # decoupled decay pulls the critics' weights toward 0 a little every step, against their growth late in a run
        critic_step = (functools.partial(torch.optim.AdamW, weight_decay=critic_weight_decay) if critic_weight_decay
                       else torch.optim.Adam)
        self.critic_opt1 = critic_step(self.critic_net1.parameters(), lr=lr_critic, fused=True)
        self.critic_opt2 = critic_step(self.critic_net2.parameters(), lr=lr_critic, fused=True)
        self.lr_at = lr_at
        self.networks = {"actor_net": self.actor_net, "critic_net1": self.critic_net1, "critic_net2": self.critic_net2,
                         "target_actor_net": self.target_actor_net, "target_critic_net1": self.target_critic_net1,
                         "target_critic_net2": self.target_critic_net2}
        self.optimizers = {"actor_opt": self.actor_opt, "critic_opt1": self.critic_opt1,
                           "critic_opt2": self.critic_opt2}

    def train(self, total_steps: int, warmup_steps: int = 0, update_every: int = 1, **kwargs) -> MetricsLog:
        if update_every != 1 and self.policy_delay != 1:
            raise ValueError(f"the policy delay counts environment steps (the actor steps when total_time_step % "
                             f"policy_delay == 0): with update_every={update_every}, policy_delay={self.policy_delay} "
                             f"would no longer mean one actor step per {self.policy_delay} critic steps; "
                             f"train with update_every=1")
        return super().train(total_steps, warmup_steps, update_every, **kwargs)

    def update(self) -> dict[str, float]:
        with one_learning_step():  # the actor and critic 1 encode a batch once (rl_course.networks)
            return super().update()

    def update_target_network(self) -> None:
        if self.total_time_step % self.policy_delay == 0:
            soft_update(self.target_critic_net1, self.critic_net1, self.tau)
            soft_update(self.target_critic_net2, self.critic_net2, self.tau)
            with torch.no_grad():  # the actor's own weights: an encoder it shares with critic 1 moved just above
                for target, source in zip(parameters_not_in(self.target_actor_net, self.target_critic_net1),
                                          parameters_not_in(self.actor_net, self.critic_net1)):
                    target.lerp_(source, self.tau)
