"""Experience replay: preallocated ring buffers that sample uniformly.

``ReplayBuffer`` keeps vector observations. ``FrameReplayBuffer`` is for pixel
tasks: it stores each frame once, as uint8, and rebuilds the k-frame stacks of
observation and next observation when sampling, exactly as the acting agent's
frame stack built them (an episode's first frame repeated to fill the stack,
never a frame of another episode).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import psutil
import torch

from rl_course.devices import default_device
from rl_course.files import CheckpointMismatchError

# rounds of redrawing a batch's unusable slots before sampling lists the usable ones: each try draws a
# usable slot with probability (usable transitions) / (slots held), so needing more means almost none is
MAX_REDRAWS = 100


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


def stack_window(newest: np.ndarray, episode_start: np.ndarray, stack_size: int) -> np.ndarray:
    """The frames a transition's two stacks are rebuilt from: ``(batch,)``, ``(batch,)`` -> ``(batch, k + 1)``.

    ``newest[i]`` is the absolute index of transition i's newest frame (that of
    its next observation), ``episode_start[i]`` that of its episode's reset
    frame. Row i lists frames ``newest - k .. newest``: the observation's stack
    is its first k, the next observation's its last k. Indices before the
    episode's start are clamped to it, the reset-frame padding of ``FrameStack``.
    """
    return np.maximum(newest[:, None] + np.arange(-stack_size, 1), episode_start[:, None])


class FrameReplayBuffer(Resumable):
    """Replay for stacked frames that stores each frame once.

    ``add`` takes the same stacks ``(k, height, width)`` the agent acts on, but
    keeps only the newest frame of the next observation (and, at an episode's
    first transition, the reset frame). Sampling rebuilds both stacks from the
    ring: frame ``t - i`` of the stack is clamped to the episode's first frame,
    as ``FrameStack`` (and gymnasium's ``FrameStackObservation`` with
    ``padding_type="reset"``) pads the start of an episode. A transition whose
    frames have been overwritten by the ring is never sampled.

    Memory: one ``height * width`` uint8 frame plus about 20 bytes per transition,
    instead of two stacks of ``k`` frames. A sample gathers each row's ``k + 1``
    frames once; its observations and next observations are two views of them
    (the network lays the batch out for its convolutions when it scales it, ``networks.batch_layout``).

    With ``n_step`` > 1 a sample is an n-step transition: the observation, its
    action, the discounted sum ``r_t + gamma r_{t+1} + ... + gamma^(n-1) r_{t+n-1}``
    of the next n rewards, and the observation n steps later, whose value the
    target discounts by ``gamma^n``. An episode that terminates within the n
    steps ends the sum there (nothing to bootstrap from); a window that the
    time limit or the newest write cuts short is not sampled, so that every
    bootstrapped sample is exactly n steps long.
    """

    SETTINGS = ("capacity", "frame_shape", "stack_size", "action_shape", "n_step", "gamma")
    STATE = ("frames", "episode_start", "has_transition", "actions", "rewards", "terminated", "truncated", "size",
             "frames_written", "current_episode_start")

    def __init__(self, capacity: int, frame_shape: tuple = (84, 84), stack_size: int = 4, action_shape: tuple = (),
                 action_dtype=np.int64, device: str | torch.device | None = None, n_step: int = 1, gamma: float = 0.99):
        if capacity <= stack_size:
            raise ValueError(f"capacity must exceed the stack size {stack_size}, got {capacity}")
        if n_step < 1 or n_step >= capacity:
            raise ValueError(f"n_step is the number of rewards summed per sample: from 1 to capacity - 1, got {n_step}")
        self.capacity, self.stack_size, self.device = (int(capacity), int(stack_size),
                                                       torch.device(device or default_device()))
        self.n_step, self.gamma = int(n_step), float(gamma)
        self.frame_shape, self.action_shape = tuple(frame_shape), tuple(action_shape)
        ensure_memory_for(capacity * int(np.prod(self.frame_shape)), f"a FrameReplayBuffer of {capacity:,} frames")
        self.frames = np.zeros((capacity, *self.frame_shape), dtype=np.uint8)
        self.episode_start = np.zeros(capacity, dtype=np.int64)  # absolute index of the slot's episode's first frame
        self.has_transition = np.zeros(capacity, dtype=bool)  # False for an episode's first frame
        self.actions = np.zeros((capacity, *self.action_shape), dtype=action_dtype)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.truncated = np.zeros(capacity, dtype=np.float32)
        self.size = 0  # transitions held
        self.frames_written = 0  # absolute index of the next frame; its slot is frames_written % capacity
        self.current_episode_start = -1  # -1: no episode open, the next add starts one

    def __len__(self) -> int:
        """The number of transitions held (reset frames are not transitions)."""
        return self.size

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.frames, self.episode_start, self.has_transition, self.actions,
                                      self.rewards, self.terminated, self.truncated))

    def _write(self, frame, transition) -> None:
        slot = self.frames_written % self.capacity
        self.frames[slot] = frame
        self.episode_start[slot] = self.current_episode_start
        self.size += (transition is not None) - int(self.has_transition[slot])
        self.has_transition[slot] = transition is not None
        if transition is not None:
            self.actions[slot], self.rewards[slot], self.terminated[slot], self.truncated[slot] = transition
        self.frames_written += 1

    def add(self, observation, action, reward, next_observation, terminated, truncated) -> None:
        """Store one transition given the stacks ``(k, height, width)`` of observation and next observation."""
        expected = (self.stack_size, *self.frame_shape)
        if np.shape(observation) != expected or np.shape(next_observation) != expected:
            raise ValueError(f"observations must be frame stacks of shape {expected}, got "
                             f"{np.shape(observation)} and {np.shape(next_observation)}")
        check_action(action, self.action_shape, self.actions.dtype)
        if self.current_episode_start < 0:  # first transition of an episode: keep the reset frame too
            self.current_episode_start = self.frames_written
            self._write(observation[-1], None)
        self._write(next_observation[-1], (action, reward, terminated, truncated))
        if terminated or truncated:
            self.current_episode_start = -1

    def truncate_last_episode(self) -> None:
        """Training stopped mid-episode: mark its last transition truncated, so the next add starts a new episode."""
        if self.current_episode_start >= 0:
            self.truncated[(self.frames_written - 1) % self.capacity] = 1.0
            self.current_episode_start = -1

    def _absolute(self, slots: np.ndarray) -> np.ndarray:
        """Absolute frame index of each slot (the newest write is ``frames_written - 1``)."""
        newest = self.frames_written - 1
        return newest - (newest - slots) % self.capacity

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly (with replacement) among those whose frames are all held."""
        if len(self) == 0:
            raise ValueError("cannot sample from an empty buffer; add transitions first")
        filled, oldest = min(self.frames_written, self.capacity), max(self.frames_written - self.capacity, 0)
        slots = np.empty(batch_size, dtype=np.int64)
        missing = np.arange(batch_size)
        for _ in range(MAX_REDRAWS):  # redraw the few slots that hold no transition or lost their first frames
            if not len(missing):
                break
            candidates = rng.integers(filled, size=len(missing))
            valid = self._sampleable(candidates, oldest)
            slots[missing[valid]] = candidates[valid]
            missing = missing[~valid]
        if len(missing):  # almost nothing is sampleable: draw from the exact list of what is, or say why not
            sampleable = np.flatnonzero(self._sampleable(np.arange(filled), oldest))
            if not len(sampleable):
                needs = (f"an n-step sample needs its {self.n_step} steps written, or its episode's end"
                         if self.n_step > 1 else "a transition needs its frames still held")
                raise ValueError(f"none of the {len(self)} transitions held can be sampled yet ({needs}); "
                                 "add more transitions before sampling (a longer warm-up)")
            slots[missing] = rng.choice(sampleable, size=len(missing))
        first, episode_start = self._absolute(slots), self.episode_start[slots]
        tensor = lambda array: torch.from_numpy(array).to(self.device)
        if self.n_step == 1:  # both stacks from one window of k + 1 frames
            stacks = self._frames(stack_window(first, episode_start, self.stack_size))
            return Batch(stacks[:, :-1], tensor(self.actions[slots]), tensor(self.rewards[slots]),
                         stacks[:, 1:], tensor(self.terminated[slots]), tensor(self.truncated[slots]))
        last, rewards, terminated, truncated = self._n_step_returns(first)
        observations = self._frames(stack_window(first, episode_start, self.stack_size))[:, :-1]
        next_observations = self._frames(stack_window(last, episode_start, self.stack_size))[:, 1:]
        return Batch(observations, tensor(self.actions[slots]), tensor(rewards),
                     next_observations, tensor(terminated), tensor(truncated))

    def _sampleable(self, slots: np.ndarray, oldest: int) -> np.ndarray:
        """Which ``slots`` hold a transition whose frames (and, n-step, whose whole window) are all held."""
        absolute = self._absolute(slots)
        first_needed = np.maximum(absolute - self.stack_size, self.episode_start[slots])
        valid = self.has_transition[slots] & (first_needed >= oldest)
        if self.n_step > 1:
            valid &= self._whole_window(absolute)
        return valid

    def _frames(self, window: np.ndarray) -> torch.Tensor:
        """The frames at absolute indices ``window`` ``(batch, m)``: ``(batch, m, height, width)`` on the device."""
        slots = torch.from_numpy((window % self.capacity).ravel())
        # torch's index_select gathers the frames about twice as fast as NumPy's fancy indexing
        frames = torch.from_numpy(self.frames).index_select(0, slots)
        return frames.view(*window.shape, *self.frame_shape).to(self.device)

    def _window(self, first: np.ndarray):
        """The n transitions from absolute index ``first`` on: ``(batch,)`` -> absolute indices, ended-before masks.

        ``ended_before[i, j]``: a transition before step j of row i ended its episode.
        """
        window = first[:, None] + np.arange(self.n_step)
        slots = window % self.capacity
        ends = np.minimum(self.terminated[slots] + self.truncated[slots], 1.0)
        ended_before = np.cumsum(ends, axis=1) - ends > 0
        return window, slots, ended_before

    def _whole_window(self, first: np.ndarray) -> np.ndarray:
        """Rows whose n steps are all written, or whose episode terminates within them."""
        window, slots, ended_before = self._window(first)
        written = window < self.frames_written
        # a step is needed unless an earlier one ended the episode; where the window is cut by the time limit
        # (truncated before its last step) the n-step target would bootstrap with the wrong discount: not sampled
        needed = ~ended_before
        complete = np.all(written | ~needed, axis=1)
        truncated_early = np.any(self.truncated[slots][:, :-1] * needed[:, :-1] > 0, axis=1) \
            & ~np.any(self.terminated[slots] * needed > 0, axis=1)
        return complete & ~truncated_early

    def _n_step_returns(self, first: np.ndarray):
        """Last absolute index, discounted reward sum, terminated and truncated flags of each n-step sample."""
        _, slots, ended_before = self._window(first)
        counted = ~ended_before
        discounts = self.gamma ** np.arange(self.n_step)
        rewards = np.sum(self.rewards[slots] * discounts * counted, axis=1, dtype=np.float32)
        steps = counted.sum(axis=1)  # n, or fewer where the episode ended first
        last = first + steps - 1
        last_slots = last % self.capacity
        return last, rewards, self.terminated[last_slots], self.truncated[last_slots]
