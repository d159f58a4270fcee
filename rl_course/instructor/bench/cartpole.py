"""DQN on CartPole-v1: this course's DQN against Stable-Baselines3's, side by side, same machine, same run.

    python -m rl_course.instructor.bench cartpole [--seeds 0 1 2] [--threads 1]

Ours is ``rl_course.dqn.DQNAgent`` (the notebook's solution, statement for
statement) with the hyperparameters of the shipped ``cartpole-dqn`` entry;
SB3's is ``stable_baselines3.DQN`` with the rl-baselines3-zoo hyperparameters
for CartPole-v1, for the zoo's 50,000 steps. Both are evaluated every 1,000
steps on 10 seeded episodes (seeds 10000..10009) and at the end on 20 (seeds
20000..20019). Wall seconds count training only: evaluation time is excluded
on both sides.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

from rl_course import dqn, pretrained

SOLVED, EVAL_EVERY = 475.0, 1000
EVAL_SEEDS, FINAL_SEEDS = range(10_000, 10_010), range(20_000, 20_020)
SB3_ZOO = dict(learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000, gamma=0.99,
               target_update_interval=10, train_freq=256, gradient_steps=128, exploration_fraction=0.16,
               exploration_final_eps=0.04, policy_kwargs=dict(net_arch=[256, 256]))
SB3_STEPS = 50_000


def summarise(evaluations: list[tuple[int, float, float]], final: float) -> dict:
    """``evaluations``: (step, train_seconds, mean return) every EVAL_EVERY steps."""
    solved = next(((step, seconds) for step, seconds, mean in evaluations if mean >= SOLVED), (None, None))
    return {"solve_steps": None if solved[0] is None else int(solved[0]),
            "solve_s": None if solved[1] is None else round(float(solved[1]), 1),
            "final": round(final, 1), "stable": all(mean >= SOLVED for _, _, mean in evaluations[-5:]),
            "train_s": round(evaluations[-1][1], 1)}


def run_ours(seed: int) -> dict:
    entry = pretrained.entry_of("cartpole-dqn")
    h, steps = entry["hyperparameters"], entry["steps"]
    env, eval_env = gym.make("CartPole-v1"), gym.make("CartPole-v1")
    agent = dqn.build_dqn_agent(env, h, steps, seed)
    metrics = agent.train(steps, warmup_steps=h["warmup_steps"], update_every=h["update_every"], eval_every=EVAL_EVERY,
                          eval_seeds=EVAL_SEEDS, eval_env=eval_env, progress=False)
    (eval_steps, means), (_, seconds) = metrics.series("eval_return"), metrics.series("train_seconds")
    return summarise(list(zip(eval_steps, seconds, means)), agent.evaluate(FINAL_SEEDS, eval_env).mean)


def sb3_mean_return(model, env, seeds) -> float:
    returns = []
    for seed in seeds:
        observation, _ = env.reset(seed=seed)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, _ = env.step(action)
            total, done = total + reward, terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def run_sb3(seed: int) -> dict:
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    eval_env = gym.make("CartPole-v1")

    class Evaluate(BaseCallback):
        """Evaluate every EVAL_EVERY steps; the time it takes is subtracted from the training clock."""

        def __init__(self):
            super().__init__()
            self.evaluations, self.evaluating_s, self.start = [], 0.0, 0.0

        def _on_training_start(self) -> None:
            self.start = time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % EVAL_EVERY == 0:
                started = time.perf_counter()
                training_s = started - self.start - self.evaluating_s
                mean = sb3_mean_return(self.model, eval_env, EVAL_SEEDS)
                self.evaluating_s += time.perf_counter() - started
                self.evaluations.append((self.num_timesteps, training_s, mean))
            return True

    model = DQN("MlpPolicy", gym.make("CartPole-v1"), seed=seed, device="cpu", verbose=0, **SB3_ZOO)
    callback = Evaluate()
    model.learn(SB3_STEPS, callback=callback)
    return summarise(callback.evaluations, sb3_mean_return(model, eval_env, FINAL_SEEDS))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.bench cartpole")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=1, help="torch threads, the same for both sides")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    results = {"ours": [], "sb3": []}
    for seed in args.seeds:  # one after the other, never at the same time
        results["ours"].append(run_ours(seed))
        results["sb3"].append(run_sb3(seed))
    print(f"{'seed':>4} {'side':<5} {'solve steps':>11} {'solve s':>8} {'train s':>8} {'final':>7} {'stable':>7}")
    for i, seed in enumerate(args.seeds):
        for side in ("ours", "sb3"):
            r = results[side][i]
            print(f"{seed:>4} {side:<5} {r['solve_steps']!s:>11} {r['solve_s']!s:>8} {r['train_s']:>8} "
                  f"{r['final']:>7} {r['stable']!s:>7}")
    figures = {"seeds": args.seeds, "threads": args.threads}
    for side in ("ours", "sb3"):
        for key in ("solve_steps", "solve_s", "final", "stable"):
            figures[f"{side}_{key}"] = [r[key] for r in results[side]]
    solve = {side: [s if s is not None else float("inf") for s in figures[f"{side}_solve_s"]] for side in results}
    ratio = float(np.median(solve["ours"]) / np.median(solve["sb3"]))
    figures["solve_ratio"] = round(ratio, 3) if np.isfinite(ratio) else None
    print(json.dumps(figures))
