"""The frame stack an agent acts on: the last k frames, newest last.

One frame shows where the ball is, not where it is going; k consecutive
frames make the state (nearly) Markov (Mnih et al. 2015). At the start of an
episode the stack is filled with copies of the reset frame, the rule
``FrameReplayBuffer`` uses to rebuild stacks and gymnasium's
``FrameStackObservation(padding_type="reset")`` follows.
"""

from __future__ import annotations

import torch


def initial_frame_stack(frame: torch.Tensor, stack_size: int) -> torch.Tensor:
    """The stack at an episode's start: ``stack_size`` copies of the reset frame ``(H, W)`` -> ``(1, k, H, W)``."""
    return torch.stack(stack_size * [frame]).unsqueeze(0)


def next_frame_stack(stack: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
    """Drop the oldest frame, append the newest: ``(1, k, H, W)``, ``(H, W)`` -> a new ``(1, k, H, W)``."""
    return torch.cat([stack[:, 1:], frame.unsqueeze(0).unsqueeze(0)], dim=1)
