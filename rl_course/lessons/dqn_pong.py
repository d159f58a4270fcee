"""The lessons of notebook 03, DQN on Pong: the frame stack, the Nature CNN and the stack window of the
frame memory; the definitions its TODO cells make, and nothing else.

One frame shows where the ball is, not where it is going; k consecutive frames make the state (nearly)
Markov (Mnih et al. 2015). At an episode's start the stack is filled with copies of the reset frame, the
rule ``FrameReplayBuffer`` rebuilds stacks by and gymnasium's ``FrameStackObservation(padding_type="reset")``
follows.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from rl_course.network_blocks import check_input


def initial_frame_stack(frame: torch.Tensor, stack_size: int) -> torch.Tensor:
    """The stack at an episode's start: ``stack_size`` copies of the reset frame ``(H, W)`` -> ``(1, k, H, W)``."""
    return torch.stack(stack_size * [frame]).unsqueeze(0)


def next_frame_stack(stack: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
    """Drop the oldest frame, append the newest: ``(1, k, H, W)``, ``(H, W)`` -> a new ``(1, k, H, W)``."""
    return torch.cat([stack[:, 1:], frame.unsqueeze(0).unsqueeze(0)], dim=1)


class NatureCNN(nn.Module):
    """The Q-network of Mnih et al. (2015), with the layer names of the DQN handout.

    ``(batch, k, 84, 84)`` uint8 -> conv1 32 8x8 stride 4 -> conv2 64 4x4 stride 2 ->
    conv3 64 3x3 stride 1 -> flatten 64*7*7 = 3136 -> fc1 512 -> fc2 ``(batch, n_actions)``, ReLU between.
    Notebook 03's solution, statement for statement (a test compares them).
    """

    def __init__(self, n_actions, stack_size=4):
        super().__init__()
        self.n_actions = n_actions
        self.input_shape = (stack_size, 84, 84)
        self.conv1 = nn.Conv2d(stack_size, 32, kernel_size=8, stride=4)
        self.conv2 = nn.Conv2d(32, 64, kernel_size=4, stride=2)
        self.conv3 = nn.Conv2d(64, 64, kernel_size=3, stride=1)
        self.fc1 = nn.Linear(3136, 512)
        self.fc2 = nn.Linear(512, n_actions)

    def forward(self, frames):
        check_input(frames, self.input_shape, "NatureCNN")
        x = frames.float() / 255.0
        x = torch.relu(self.conv1(x))
        x = torch.relu(self.conv2(x))
        x = torch.relu(self.conv3(x))
        x = torch.relu(self.fc1(x.flatten(start_dim=1)))
        return self.fc2(x)


def stack_window(newest: np.ndarray, episode_start: np.ndarray, stack_size: int) -> np.ndarray:
    """The frames a transition's two stacks are rebuilt from: ``(batch,)``, ``(batch,)`` -> ``(batch, k + 1)``.

    ``newest[i]`` is the absolute index of transition i's newest frame (that of
    its next observation), ``episode_start[i]`` that of its episode's reset
    frame. Row i lists frames ``newest - k .. newest``: the observation's stack
    is its first k, the next observation's its last k. Indices before the
    episode's start are clamped to it, the reset-frame padding of ``FrameStack``.
    """
    return np.maximum(newest[:, None] + np.arange(-stack_size, 1), episode_start[:, None])
