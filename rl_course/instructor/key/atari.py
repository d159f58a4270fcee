"""Answers of notebook 03's checks: the stack window of the frame replay buffer."""

from __future__ import annotations

import numpy as np

from rl_course.checks.atari import STACK, stored_pong_rollout
from rl_course.lessons import dqn_pong


def stack_window(seed: int) -> dict:
    _, newest, starts, _ = stored_pong_rollout(seed)
    offsets = np.arange(-STACK, 1)
    return {"expected": dqn_pong.stack_window(newest, starts, STACK), "mistakes": {
        "reaches into the previous episode; clamp each index to the episode's first frame (np.maximum)":
            newest[:, None] + offsets,
        "clamps with np.minimum; indices before the episode's first frame must be raised to it (np.maximum)":
            np.minimum(newest[:, None] + offsets, starts[:, None]),
        "lists the frames newest first; the stack keeps them oldest first, newest last":
            np.maximum(newest[:, None] + offsets, starts[:, None])[:, ::-1],
        "is one frame late: the window ends at the newest frame, newest - k .. newest":
            np.maximum(newest[:, None] + offsets + 1, starts[:, None]),
        "is one frame early: the window ends at the newest frame, newest - k .. newest":
            np.maximum(newest[:, None] + offsets - 1, starts[:, None]),
    }}
