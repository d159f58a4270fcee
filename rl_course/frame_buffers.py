"""Experience replay for pixels: a ring that stores each frame once, as uint8, and rebuilds the k-frame
stacks of observation and next observation when sampling, exactly as the acting agent's frame stack
built them (an episode's first frame repeated to fill the stack, never a frame of another episode),
through notebook 03's ``stack_window``.
"""

from __future__ import annotations

import numpy as np
import torch

from rl_course.buffers import Batch, Resumable, check_action, ensure_memory_for
from rl_course.devices import default_device
from rl_course.lessons.dqn_pong import stack_window

# rounds of redrawing a batch's unusable slots before sampling lists the usable ones: each try draws a
# usable slot with probability (usable transitions) / (slots held), so needing more means almost none is
MAX_REDRAWS = 100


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
    (the network lays the batch out for its convolutions when it scales it, ``network_blocks.batch_layout``).

    With ``n_step`` > 1 a sample is an n-step transition: the observation, its
    action, the discounted sum ``r_t + gamma r_{t+1} + ... + gamma^(n-1) r_{t+n-1}``
    of the next n rewards, and the observation n steps later, whose value the
    target discounts by ``gamma^n``. An episode that terminates within the n
    steps ends the sum there (nothing to bootstrap from); a window that the
    time limit or the newest write cuts short is not sampled, so that every
    bootstrapped sample is exactly n steps long.

    With ``shift`` > 0 each sampled stack is moved by a random whole number of pixels, up to ``shift``
    each way, its edge pixels repeated to fill (:func:`random_shift`): the observations and the next
    observations each their own shift. A critic then has to value the same scene wherever it sits in the
    frame, which regularises it (the random-shift augmentation of DrQ, Kostrikov et al. 2020, and of
    DrQ-v2, Yarats et al. 2021); the agent acts on unshifted frames.
    """

    SETTINGS = ("capacity", "frame_shape", "stack_size", "action_shape", "n_step", "gamma", "shift")
    STATE = ("frames", "episode_start", "has_transition", "actions", "rewards", "terminated", "truncated", "size",
             "frames_written", "current_episode_start")

    def __init__(self, capacity: int, frame_shape: tuple = (84, 84), stack_size: int = 4, action_shape: tuple = (),
                 action_dtype=np.int64, device: str | torch.device | None = None, n_step: int = 1, gamma: float = 0.99,
                 shift: int = 0):
        if capacity <= stack_size:
            raise ValueError(f"capacity must exceed the stack size {stack_size}, got {capacity}")
        if n_step < 1 or n_step >= capacity:
            raise ValueError(f"n_step is the number of rewards summed per sample: from 1 to capacity - 1, got {n_step}")
        self.capacity, self.stack_size, self.device = (int(capacity), int(stack_size),
                                                       torch.device(device or default_device()))
        if not 0 <= shift < min(frame_shape):
            raise ValueError(f"shift is the most pixels a sampled frame moves: from 0 to under the frame's size, "
                             f"got {shift}")
        self.n_step, self.gamma, self.shift = int(n_step), float(gamma), int(shift)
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
            observations, next_observations = stacks[:, :-1], stacks[:, 1:]
            rewards, terminated, truncated = self.rewards[slots], self.terminated[slots], self.truncated[slots]
        else:
            last, rewards, terminated, truncated = self._n_step_returns(first)
            observations = self._frames(stack_window(first, episode_start, self.stack_size))[:, :-1]
            next_observations = self._frames(stack_window(last, episode_start, self.stack_size))[:, 1:]
        if self.shift:
            observations = random_shift(observations, self.shift, rng)
            next_observations = random_shift(next_observations, self.shift, rng)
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


def random_shift(stacks: torch.Tensor, shift: int, rng: np.random.Generator) -> torch.Tensor:
    """Each stack moved by its own random whole-pixel offset, up to ``shift`` each way, edges repeated.

    ``(batch, k, height, width)`` -> the same shape and dtype: every frame of a row moves together, so the
    motion the stack shows is kept. Padding by repeating the edge and cropping back, done as one gather of
    clamped indices.
    """
    batch, k, height, width = stacks.shape
    offsets = torch.from_numpy(rng.integers(-shift, shift + 1, size=(batch, 2))).to(stacks.device)
    rows = (torch.arange(height, device=stacks.device) + offsets[:, :1]).clamp(0, height - 1)  # (batch, height)
    columns = (torch.arange(width, device=stacks.device) + offsets[:, 1:]).clamp(0, width - 1)  # (batch, width)
    pixels = (rows[:, :, None] * width + columns[:, None, :]).view(batch, 1, height * width)
    return stacks.reshape(batch, k, height * width).gather(2, pixels.expand(batch, k, -1)).view(stacks.shape)
