"""The frame stack an agent acts on: the last k frames, newest last.

One frame shows where the ball is, not where it is going; k consecutive
frames make the state (nearly) Markov (Mnih et al. 2015). At the start of an
episode the stack is filled with copies of the reset frame, the rule
``FrameReplayBuffer`` uses to rebuild stacks and gymnasium's
``FrameStackObservation(padding_type="reset")`` follows.
"""

from __future__ import annotations

import numpy as np
import torch


def initial_frame_stack(frame: torch.Tensor, stack_size: int) -> torch.Tensor:
    """The stack at an episode's start: ``stack_size`` copies of the reset frame ``(H, W)`` -> ``(1, k, H, W)``."""
    return torch.stack(stack_size * [frame]).unsqueeze(0)


def next_frame_stack(stack: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
    """Drop the oldest frame, append the newest: ``(1, k, H, W)``, ``(H, W)`` -> a new ``(1, k, H, W)``."""
    return torch.cat([stack[:, 1:], frame.unsqueeze(0).unsqueeze(0)], dim=1)


class FrameStack:
    """``reset(frame)`` and ``step(frame)`` return the stack ``(k, height, width)``, a new array each time."""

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
