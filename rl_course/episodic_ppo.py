"""PPO on whole seeded episodes: notebook 07's PPO driving CarRacing from pixels, in a run that resumes exactly.

    ppo = build_ppo_agent(pretrained.entry_of("carracing-ppo"), seed=0)
    metrics = ppo.run(200_000, eval_every=10_000, eval_seeds=range(20_000, 20_005), eval_env=env,
                      checkpoint_path=Path("runs/ppo.pt"), snapshot_dir=Path("runs/ppo-snapshots"))

A CarRacing episode is 250 agent steps of rendering, and no environment's state can be saved in the
middle of one. So each rollout plays one whole episode in each environment, from a reset with a seed
of its own, and the run checkpoints between rollouts: a resumed run plays the same tracks with the
same random draws as one that never stopped. Shapes: frame stacks ``(k, 64, 64)`` uint8, actions
``(3,)``, a rollout's episodes end to end in one column ``(T, 1)``.
"""

from __future__ import annotations

import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rl_course import pretrained
from rl_course.evaluation import evaluate
from rl_course.files import atomic_write, read_torch_file
from rl_course.metrics import MetricsLog
from rl_course.policy_gradients import PPO, Rollout

POLICY_NETWORK = "actor_critic"  # the name the weights files keep the networks under
FIRST_TRACK = 1_000_000  # training's tracks: seed s drives FIRST_TRACK * (s + 1) on, far from every evaluation's


class EpisodicPPO(PPO):
    """PPO whose every rollout plays one whole episode in each environment, each from a seeded reset.

    Rollout ``r`` drives the tracks ``first_track + r * n_envs + k`` for environments ``k = 0 .. n_envs - 1``.
    The episodes lie end to end in one column, ``(T, 1)`` with T their steps together; each episode's
    last step is terminated or truncated, where ``generalized_advantages`` ends the sum. ``envs`` is a
    ``SyncVectorEnv`` whose autoreset is not used: its environments are stepped one by one, their
    networks' passes batched. ``metrics`` logs each episode's return, each update's figures and the evaluations.
    With ``anneal_lr``, :meth:`run` lowers the learning rate linearly from ``lr`` to 0 over its steps, as the
    PPO paper's Atari runs do: late updates, on a policy that already drives, move it less.
    """

    def __init__(self, envs: gym.vector.SyncVectorEnv, seed: int, first_track: int, anneal_lr: bool = False,
                 **settings):
        self.first_track, self.rollouts, self.anneal_lr = first_track, 0, anneal_lr
        self.metrics = MetricsLog()
        self.train_seconds = self.eval_seconds = 0.0
        super().__init__(envs, seed, **settings)

    def _start(self, seed: int) -> None:
        pass  # each rollout resets its environments itself

    def collect(self) -> Rollout:
        """One episode in each environment with the current policy, stepped side by side."""
        envs = self.envs.envs
        first = self.first_track + self.rollouts * len(envs)
        observations = [torch.as_tensor(env.reset(seed=first + k)[0]) for k, env in enumerate(envs)]
        columns = [{name: [] for name in Rollout.__dataclass_fields__} for _ in envs]
        returns, live = np.zeros(len(envs)), list(range(len(envs)))
        while live:
            states = torch.stack([observations[k] for k in live])
            with torch.no_grad():
                distribution, values = self.networks.policy_and_value(states)
                actions = distribution.sample()
                log_probs = distribution.log_prob(actions)
            still_live = []
            for row, k in enumerate(live):
                observation, reward, terminated, truncated, _ = envs[k].step(actions[row].numpy())
                observations[k] = torch.as_tensor(observation)
                returns[k] += reward
                for name, value in (("observations", states[row]), ("actions", actions[row]),
                                    ("log_probs", log_probs[row]), ("values", values[row]),
                                    ("rewards", float(reward)), ("terminated", float(terminated)),
                                    ("truncated", float(truncated))):
                    columns[k][name].append(torch.as_tensor(value))
                if terminated or truncated:
                    self.total_steps += len(columns[k]["rewards"])
                    self.metrics.log(self.total_steps, episode_return=returns[k])
                else:
                    still_live.append(k)
            live = still_live
        with torch.no_grad():  # V(s') is the next row's V(s); after an episode's last step, its last state's
            last_values = self.networks.value(torch.stack(observations))
        for k, column in enumerate(columns):
            column["next_values"] = [*column["values"][1:], last_values[k]]
        self.rollouts += 1
        return Rollout(**{name: torch.stack([value for column in columns for value in column[name]]).unsqueeze(1)
                          for name in Rollout.__dataclass_fields__})

    def run(self, total_steps: int, *, eval_every: int, eval_seeds, eval_env: gym.Env,
            checkpoint_path: Path | None = None, snapshot_dir: Path | None = None) -> MetricsLog:
        """Rollouts and updates until ``total_steps`` agent steps; at the first rollout's end past each multiple
        of ``eval_every`` (and at the run's end), the greedy policy drives ``eval_seeds`` on ``eval_env``,
        its weights saved in ``snapshot_dir`` as ``step{N}.pt``; a checkpoint after every rollout."""
        while self.total_steps < total_steps:
            started, before = time.perf_counter(), self.total_steps
            if self.anneal_lr:
                for group in self.optimizer.param_groups:
                    group["lr"] = self.lr * (1 - self.total_steps / total_steps)
            figures = self.update(self.collect())
            self.metrics.log(self.total_steps, **figures)
            self.train_seconds += time.perf_counter() - started
            if self.total_steps // eval_every > before // eval_every or self.total_steps >= total_steps:
                started = time.perf_counter()
                result = evaluate(eval_env, self.policy(), eval_seeds)
                self.metrics.log(self.total_steps, eval_return=result.mean, eval_episodes=len(eval_seeds))
                if snapshot_dir is not None:
                    self.save(snapshot_dir / f"step{self.total_steps}.pt")
                self.eval_seconds += time.perf_counter() - started
                print(f"agent step {self.total_steps:,}: evaluation {result.mean:.1f}", flush=True)
            if checkpoint_path is not None:
                self.save_checkpoint(checkpoint_path)
        return self.metrics

    def save(self, path: Path) -> None:
        """The networks' weights, as a registry entry's weights file keeps them."""
        path.parent.mkdir(parents=True, exist_ok=True)
        weights = {"agent": type(self).__name__, "networks": {POLICY_NETWORK: self.networks.state_dict()}}
        atomic_write(path, lambda temporary: torch.save(weights, temporary))

    def state_dict(self) -> dict:
        """All a resumed run needs, taken between two rollouts: networks, optimiser, random states, counters, log."""
        return {"networks": self.networks.state_dict(), "optimizer": self.optimizer.state_dict(),
                "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                "rollouts": self.rollouts, "total_steps": self.total_steps, "metrics": dict(self.metrics.history),
                "train_seconds": self.train_seconds, "eval_seconds": self.eval_seconds}

    def load_state_dict(self, state: dict) -> None:
        self.networks.load_state_dict(state["networks"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.rollouts, self.total_steps = state["rollouts"], state["total_steps"]
        self.metrics.restore(state["metrics"])
        self.train_seconds, self.eval_seconds = state["train_seconds"], state["eval_seconds"]

    def save_checkpoint(self, path: Path) -> None:
        """:meth:`state_dict` to ``path``, atomically and durably."""
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda temporary: torch.save(self.state_dict(), temporary))

    def load_checkpoint(self, path: Path) -> None:
        self.load_state_dict(read_torch_file(path, "cpu", "checkpoint", "delete it to start the run afresh"))


def carracing_envs(n_envs: int, **carracing_kwargs) -> gym.vector.SyncVectorEnv:
    """``n_envs`` of notebook 05's CarRacing, each ``make_carracing(**carracing_kwargs)``."""
    from rl_course.envs import make_carracing
    return gym.vector.SyncVectorEnv([lambda: make_carracing(**carracing_kwargs) for _ in range(n_envs)])


def build_ppo_agent(entry: dict, seed: int) -> EpisodicPPO:
    """The agent of a ``"ppo"`` registry entry: its environments (training's reward), tracks and settings."""
    h = dict(entry["hyperparameters"])
    envs = gym.vector.SyncVectorEnv([lambda: pretrained.make_env(entry, **entry.get("train_env_kwargs", {}))
                                     for _ in range(h.pop("n_envs"))])
    h["hidden"] = tuple(h["hidden"])
    return EpisodicPPO(envs, seed, first_track=FIRST_TRACK * (seed + 1), **h)
