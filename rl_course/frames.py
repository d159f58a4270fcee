"""The frame stack an agent acts on: the last k frames, newest last.

One frame shows where the ball is, not where it is going; k consecutive
frames make the state (nearly) Markov (Mnih et al. 2015). At the start of an
episode the stack is filled with copies of the reset frame, the rule
``FrameReplayBuffer`` uses to rebuild stacks and gymnasium's
``FrameStackObservation(padding_type="reset")`` follows.
"""

from __future__ import annotations

import numpy as np


class FrameStack:
    """``reset(frame)`` and ``step(frame)`` return the stack ``(k, height, width)``, a new array each time."""

    def __init__(self, stack_size: int = 4):
        if stack_size < 1:
            raise ValueError(f"stack_size must be at least 1, got {stack_size}")
        self.stack_size = stack_size
        self.frames: np.ndarray | None = None

    def reset(self, frame: np.ndarray) -> np.ndarray:
        frame = np.asarray(frame)
        self.frames = np.repeat(frame[None], self.stack_size, axis=0)
        return self.frames.copy()

    def step(self, frame: np.ndarray) -> np.ndarray:
        if self.frames is None:
            raise RuntimeError("call reset(first_frame) before step(frame)")
        frame = np.asarray(frame)
        if frame.shape != self.frames.shape[1:]:
            raise ValueError(f"frames must have shape {self.frames.shape[1:]}, got {frame.shape}")
        self.frames = np.concatenate([self.frames[1:], frame[None]])
        return self.frames.copy()
