"""Evaluate a policy on fixed seeds: the same seeds give the same table, every time."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np


@dataclass(frozen=True)
class Evaluation:
    """Per-episode results of :func:`evaluate`; episode ``i`` was reset with ``seeds[i]``."""

    seeds: tuple[int, ...]
    returns: np.ndarray  # (n_episodes,)
    lengths: np.ndarray  # (n_episodes,)

    @property
    def mean(self) -> float:
        return float(self.returns.mean())

    @property
    def std(self) -> float:
        return float(self.returns.std())

    def summary(self) -> dict:
        """``{"episodes", "mean", "std", "min", "max"}`` of the returns."""
        return {"episodes": len(self.seeds), "mean": round(self.mean, 4), "std": round(self.std, 4),
                "min": round(float(self.returns.min()), 4), "max": round(float(self.returns.max()), 4)}

    def table(self, max_rows: int = 10) -> str:
        """A text table: one row per episode (the first ``max_rows``), then mean and std."""
        lines = [f"{'seed':>8} {'return':>10} {'length':>7}"]
        for seed, ret, length in list(zip(self.seeds, self.returns, self.lengths))[:max_rows]:
            lines.append(f"{seed:>8} {ret:>10.2f} {length:>7d}")
        if len(self.seeds) > max_rows:
            lines.append(f"{'...':>8} ({len(self.seeds) - max_rows} more episodes)")
        lines.append(f"{'mean':>8} {self.mean:>10.3f} {self.lengths.mean():>7.1f}")
        lines.append(f"{'std':>8} {self.std:>10.3f}")
        return "\n".join(lines)


def evaluate(env: gym.Env, policy: Callable, seeds: Sequence[int]) -> Evaluation:
    """Run ``policy(observation) -> action`` for one episode per seed.

    The episode ends on termination or truncation (the environment's time
    limit). Returns each episode's undiscounted return and length.
    """
    if len(seeds) == 0:
        raise ValueError("evaluate needs at least one seed")
    returns, lengths = np.zeros(len(seeds)), np.zeros(len(seeds), dtype=int)
    for episode, seed in enumerate(seeds):
        observation, _ = env.reset(seed=int(seed))
        done = False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(policy(observation))
            returns[episode] += reward
            lengths[episode] += 1
            done = terminated or truncated
    return Evaluation(tuple(int(s) for s in seeds), returns, lengths)


def estimated_and_true_values(estimate: Callable, policy: Callable, env: gym.Env, seeds: Sequence[int],
                              gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """The critic's value of each start state next to the policy's true discounted return from it.

    ``estimate(observation) -> float`` is e.g. Q(s, mu(s)); the true value is a
    Monte Carlo rollout of ``policy`` from the same reset, discounted by ``gamma``,
    until the episode ends. Give an ``env`` whose time limit is long enough for
    gamma^limit to vanish (the critic bootstraps through truncation, so it
    estimates the untruncated return). Returns ``(estimated, true)``, each ``(len(seeds),)``.
    Overestimation shows as estimated > true (Fujimoto et al. 2018, figure 1).
    """
    estimated, true = np.zeros(len(seeds)), np.zeros(len(seeds))
    for i, seed in enumerate(seeds):
        observation, _ = env.reset(seed=int(seed))
        estimated[i] = float(estimate(observation))
        discount, done = 1.0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(policy(observation))
            true[i] += discount * reward
            discount *= gamma
            done = terminated or truncated
    return estimated, true


DRIVE_FIGURES = ("return", "speed", "brake", "tiles", "grass_steps")


def drive_statistics(policy, env: gym.Env, seeds) -> np.ndarray:
    """What a return hides, from one greedy drive per track: ``(len(seeds), 5)``, the columns
    :data:`DRIVE_FIGURES`: the task's return, the car's mean speed, its mean brake (as the wheels
    applied it, after any cap), the share of the track's tiles visited, and the agent steps that
    ended with all four wheels on the grass. ``env`` is a CarRacing (``rl_course.envs.make_carracing``)."""
    rows = []
    for seed in seeds:
        observation, _ = env.reset(seed=seed)
        race, total, speeds, brakes, on_grass, done = env.unwrapped, 0.0, [], [], 0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(policy(observation))
            total += reward
            speeds.append(np.linalg.norm(race.car.hull.linearVelocity))
            brakes.append(race.car.wheels[0].brake)
            on_grass += all(len(wheel.tiles) == 0 for wheel in race.car.wheels)
            done = terminated or truncated
        rows.append((total, np.mean(speeds), np.mean(brakes), race.tile_visited_count / len(race.track), on_grass))
    return np.array(rows)
