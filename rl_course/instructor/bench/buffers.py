"""Frame replay memory and sampling speed, ours against Stable-Baselines3, on the same Pong frames.

    python -m rl_course.instructor.bench buffers [--capacity 100000] [--samples 1000]

Both buffers hold ``capacity`` transitions of 4-frame 84x84 stacks built from a
real Pong rollout (cycled to fill the buffers); each then samples batches of 32
as torch tensors on the CPU, alternating, and the median time per batch is reported.
SB3's buffer is ``ReplayBuffer(optimize_memory_usage=True)``, which stores each
stack once and reads the next observation from the following slot.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

from rl_course.envs import make_atari
from rl_course.frame_buffers import FrameReplayBuffer
from rl_course.lessons.dqn_pong import initial_frame_stack, next_frame_stack

STACK, BATCH = 4, 32


class FrameStack:
    """The stacks of a rollout, built from notebook 03's lesson: ``reset(frame)`` and ``step(frame)`` return the
    stack ``(k, height, width)``, a new array each time."""

    def __init__(self, stack_size: int = 4):
        if stack_size < 1:
            raise ValueError(f"stack_size must be at least 1, got {stack_size}")
        self.stack_size = stack_size
        self.frames: np.ndarray | None = None

    def reset(self, frame: np.ndarray) -> np.ndarray:
        self.frames = initial_frame_stack(torch.as_tensor(np.asarray(frame)), self.stack_size)[0].numpy()
        return self.frames.copy()

    def step(self, frame: np.ndarray) -> np.ndarray:
        if self.frames is None:
            raise RuntimeError("call reset(first_frame) before step(frame)")
        frame = np.asarray(frame)
        if frame.shape != self.frames.shape[1:]:
            raise ValueError(f"frames must have shape {self.frames.shape[1:]}, got {frame.shape}")
        self.frames = next_frame_stack(torch.from_numpy(self.frames).unsqueeze(0), torch.as_tensor(frame))[0].numpy()
        return self.frames.copy()


def pong_transitions(n_steps: int, seed: int = 0):
    """``n_steps`` transitions (stack, action, reward, next_stack, terminated, truncated) of random Pong play."""
    env, stack = make_atari("ALE/Pong-v5"), FrameStack(STACK)
    rng = np.random.default_rng(seed)
    observation = stack.reset(env.reset(seed=seed)[0])
    transitions = []
    for _ in range(n_steps):
        action = int(rng.integers(env.action_space.n))
        frame, reward, terminated, truncated, _ = env.step(action)
        next_observation = stack.step(frame)
        transitions.append((observation, action, float(reward), next_observation, terminated, truncated))
        observation = stack.reset(env.reset()[0]) if terminated or truncated else next_observation
    return transitions


def median_us(sample, rng, n: int) -> float:
    times = []
    for _ in range(n):
        start = time.perf_counter_ns()
        sample(rng)
        times.append(time.perf_counter_ns() - start)
    return float(np.median(times)) / 1e3


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.bench buffers")
    parser.add_argument("--capacity", type=int, default=100_000)
    parser.add_argument("--samples", type=int, default=1000, help="batches timed per buffer")
    args = parser.parse_args(argv)
    from stable_baselines3.common.buffers import ReplayBuffer as SB3ReplayBuffer

    rollout = pong_transitions(3000)
    ours = FrameReplayBuffer(args.capacity, (84, 84), STACK)
    sb3 = SB3ReplayBuffer(args.capacity, gym.spaces.Box(0, 255, (STACK, 84, 84), np.uint8), gym.spaces.Discrete(6),
                          device="cpu", optimize_memory_usage=True, handle_timeout_termination=False)
    for i in range(args.capacity):
        obs, action, reward, next_obs, terminated, truncated = rollout[i % len(rollout)]
        ours.add(obs, action, reward, next_obs, terminated, truncated)
        sb3.add(obs[None], next_obs[None], np.array([action]), np.array([reward]), np.array([terminated]), [{}])
    sb3_bytes = sum(a.nbytes for a in (sb3.observations, sb3.actions, sb3.rewards, sb3.dones, sb3.timeouts))

    rng = np.random.default_rng(0)
    median_us(lambda r: ours.sample(BATCH, r), rng, 50)  # warm-up: caches, allocator
    median_us(lambda r: sb3.sample(BATCH), rng, 50)
    ours_us, sb3_us = [], []
    for _ in range(5):  # interleaved rounds, so a busy moment hurts both sides alike
        ours_us.append(median_us(lambda r: ours.sample(BATCH, r), rng, args.samples // 5))
        sb3_us.append(median_us(lambda r: sb3.sample(BATCH), rng, args.samples // 5))
    result = {"capacity": args.capacity, "bytes_per_transition": round(ours.nbytes / args.capacity, 1),
              "sb3_bytes_per_transition": round(sb3_bytes / args.capacity, 1),
              "sample_us": round(float(np.median(ours_us)), 1), "sb3_sample_us": round(float(np.median(sb3_us)), 1)}
    result["sample_ratio"] = round(result["sample_us"] / result["sb3_sample_us"], 3)
    print(f"{'buffer':<36}{'bytes/transition':>18}{'sample 32 (us)':>16}")
    print(f"{'rl_course FrameReplayBuffer':<36}{result['bytes_per_transition']:>18,.0f}{result['sample_us']:>16.1f}")
    print(f"{'SB3 ReplayBuffer(optimize_memory)':<36}{result['sb3_bytes_per_transition']:>18,.0f}"
          f"{result['sb3_sample_us']:>16.1f}")
    print(json.dumps(result))
