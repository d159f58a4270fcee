"""Experience replay: the batch a learning step samples, the memory an agent needs, and ``ReplayBuffer``,
a preallocated ring of transitions with vector observations that samples uniformly.

Pixel tasks use :class:`rl_course.frame_buffers.FrameReplayBuffer`, built on notebook 03's lesson.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import psutil
import torch

from rl_course.devices import default_device
from rl_course.files import CheckpointMismatchError


@dataclass(frozen=True)
class Batch:
    """A sampled mini-batch, as torch tensors on the buffer's device.

    observations, next_observations: ``(batch, *observation_shape)``
    actions: ``(batch, *action_shape)``; rewards, terminated, truncated: ``(batch,)``
    (``terminated`` and ``truncated`` as float 0/1, ready for ``1 - terminated``).
    """

    observations: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_observations: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor


class ReplayMemory(Protocol):
    """What an agent needs of its replay memory (:class:`ReplayBuffer`, :class:`FrameReplayBuffer`)."""

    device: torch.device

    def __len__(self) -> int: ...

    def add(self, observation, action, reward: float, next_observation, terminated: bool, truncated: bool) -> None:
        """Store one transition."""

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """A mini-batch of ``batch_size`` transitions, as tensors on ``device``."""

    def truncate_last_episode(self) -> None:
        """Training stopped mid-episode: its last transition counts as truncated."""

    def state_dict(self) -> dict:
        """Everything a checkpoint keeps of the memory."""

    def load_state_dict(self, state: dict) -> None:
        """Take a saved ``state_dict``, or refuse it and change nothing."""


class Resumable:
    """``state_dict`` / ``load_state_dict`` of a buffer, for checkpoints: its ``SETTINGS`` (what it was built
    with) and its ``STATE`` (its arrays, ring position and counters).

    A state saved with other settings is refused, naming each difference, rather than taken over by a
    buffer the run now builds otherwise.
    """

    SETTINGS: tuple[str, ...] = ()
    STATE: tuple[str, ...] = ()

    def state_dict(self) -> dict:
        return {name: getattr(self, name) for name in (*self.SETTINGS, *self.STATE)}

    def load_state_dict(self, state: dict) -> None:
        """Take ``state``'s arrays and counters, all or none: a state that does not fit changes nothing."""
        mine = self.state_dict()
        unknown, missing = sorted(set(state) - set(mine)), sorted(set(mine) - set(state))
        if unknown or missing:
            raise KeyError(f"a {type(self).__name__} state has {sorted(mine)}; this one lacks {missing} "
                           f"and has {unknown} besides")
        differences = [f"{name} {_plain(state[name])} there, {_plain(mine[name])} here" for name in self.SETTINGS
                       if _plain(state[name]) != _plain(mine[name])]
        if differences:
            raise CheckpointMismatchError(f"the saved {type(self).__name__} was built otherwise: "
                                          f"{'; '.join(differences)}; build it as the saved run did, or start "
                                          "the run afresh")
        for name, value in state.items():
            if isinstance(mine[name], np.ndarray) and np.shape(value) != mine[name].shape:
                raise ValueError(f"{name}: this buffer has shape {mine[name].shape}, the state {np.shape(value)}; "
                                 "build the buffer with the capacity and shapes of the saved one")
        for name, value in state.items():
            setattr(self, name, value)


def _plain(value):
    """A setting as saved and compared: tuples and lists alike (a checkpoint may turn one into the other)."""
    return list(value) if isinstance(value, (tuple, list)) else value


def ensure_memory_for(n_bytes: int, what: str) -> None:
    """Refuse, before allocating, a buffer that would not fit in free memory."""
    available = psutil.virtual_memory().available
    if n_bytes > available:
        raise MemoryError(f"{what} needs {n_bytes / 2**30:.1f} GiB but only {available / 2**30:.1f} GiB "
                          "of memory is free; lower its capacity")


def check_action(action, shape: tuple, dtype: np.dtype) -> None:
    """Refuse an action the memory cannot store as it is: of another shape, or a continuous action where
    the memory holds integers (a discrete space's), which storing would truncate."""
    if np.shape(action) != shape:
        raise ValueError(f"actions must have shape {shape}, got {np.shape(action)}")
    if np.issubdtype(dtype, np.integer) and not np.issubdtype(np.asarray(action).dtype, np.integer):
        raise TypeError(f"this memory stores {dtype} actions, a discrete space's; got {np.asarray(action).dtype} "
                        "(continuous actions): build it with action_dtype=np.float32")


class ReplayBuffer(Resumable):
    """A ring of the last ``capacity`` transitions with vector observations.

    Arrays are allocated once; dtypes are kept (uint8 stays uint8 until the network). Actions are
    stored as ``action_dtype``: int64, a discrete space's, unless told otherwise (float32 for continuous ones).
    """

    SETTINGS = ("capacity", "observation_shape", "action_shape")
    STATE = ("observations", "next_observations", "actions", "rewards", "terminated", "truncated", "position", "size")

    def __init__(self, capacity: int, observation_shape: tuple, action_shape: tuple = (),
                 observation_dtype=np.float32, action_dtype=np.int64, device: str | torch.device | None = None):
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self.capacity, self.device = int(capacity), torch.device(device or default_device())
        self.observation_shape, self.action_shape = tuple(observation_shape), tuple(action_shape)
        observation_bytes = np.dtype(observation_dtype).itemsize * int(np.prod(self.observation_shape))
        ensure_memory_for(2 * capacity * observation_bytes, f"a ReplayBuffer of {capacity:,} transitions")
        self.observations = np.zeros((capacity, *self.observation_shape), dtype=observation_dtype)
        self.next_observations = np.zeros_like(self.observations)
        self.actions = np.zeros((capacity, *self.action_shape), dtype=action_dtype)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.truncated = np.zeros(capacity, dtype=np.float32)
        self.position, self.size = 0, 0

    def __len__(self) -> int:
        return self.size

    def add(self, observation, action, reward, next_observation, terminated, truncated) -> None:
        """Store one transition, overwriting the oldest once the buffer is full."""
        observation, next_observation = np.asarray(observation), np.asarray(next_observation)
        if observation.shape != self.observation_shape or next_observation.shape != self.observation_shape:
            raise ValueError(f"observations must have shape {self.observation_shape}, got "
                             f"{observation.shape} and {next_observation.shape}")
        check_action(action, self.action_shape, self.actions.dtype)
        i = self.position
        self.observations[i], self.next_observations[i] = observation, next_observation
        self.actions[i], self.rewards[i] = action, reward
        self.terminated[i], self.truncated[i] = terminated, truncated
        self.position = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def truncate_last_episode(self) -> None:
        """Training stopped mid-episode: mark its last transition truncated (it still bootstraps)."""
        if self.size:
            self.truncated[(self.position - 1) % self.capacity] = 1.0

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly (with replacement)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer; add transitions first")
        index = rng.integers(self.size, size=batch_size)
        return self._batch(self.observations[index], index, self.next_observations[index])

    def _batch(self, observations, index, next_observations) -> Batch:
        tensor = lambda array: torch.from_numpy(np.ascontiguousarray(array)).to(self.device)
        return Batch(tensor(observations), tensor(self.actions[index]), tensor(self.rewards[index]),
                     tensor(next_observations), tensor(self.terminated[index]), tensor(self.truncated[index]))
