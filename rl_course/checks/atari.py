"""Checks for notebook 03: the frame stack of the DQN handout, the Nature DQN network and the
frame replay buffer's stack window."""

from __future__ import annotations

import functools
from itertools import pairwise

import numpy as np
import torch
from torch import nn

from rl_course import frame_buffers
from rl_course.checks._core import equal, expect, passed, run_student, tensors_close, tensors_equal
from rl_course.checks._key import answer
from rl_course.envs import make_atari

STACK = 4


def _pong_frames(seed: int, steps: int):
    """Frames of a seeded random Pong rollout, and gymnasium's own 4-frame stacks of the same rollout."""
    single, stacked = make_atari("ALE/Pong-v5"), make_atari("ALE/Pong-v5", stack_size=STACK)
    rng = np.random.default_rng(seed)
    frames, stacks = [single.reset(seed=seed)[0]], [stacked.reset(seed=seed)[0]]
    for _ in range(steps):
        action = int(rng.integers(single.action_space.n))
        frames.append(single.step(action)[0])
        stacks.append(stacked.step(action)[0])
    return frames, stacks


def frame_stack(initial_frame_stack, next_frame_stack, seed: int = 0) -> None:
    """Check ``initial_frame_stack(frame, k)`` and ``next_frame_stack(stack, frame)`` against gymnasium's
    ``FrameStackObservation`` on real Pong frames."""
    name = "frame_stack"
    frames, expected = _pong_frames(seed, 12)
    stack = run_student(initial_frame_stack, torch.from_numpy(frames[0]), STACK)
    if not isinstance(stack, torch.Tensor) or tuple(stack.shape) != (1, STACK, 84, 84):
        shape = tuple(stack.shape) if isinstance(stack, torch.Tensor) else type(stack).__name__
        raise AssertionError(f"{name}: initial_frame_stack must return a tensor of shape (1, 4, 84, 84), got {shape}")
    if not equal(stack[0].numpy(), expected[0]):
        raise AssertionError(f"{name}: at reset every slot of the stack holds the reset frame")
    for t, frame in enumerate(frames[1:], start=1):
        previous = stack.clone()
        new = run_student(next_frame_stack, stack, torch.from_numpy(frame))
        if not isinstance(new, torch.Tensor) or tuple(new.shape) != (1, STACK, 84, 84):
            shape = tuple(new.shape) if isinstance(new, torch.Tensor) else type(new).__name__
            raise AssertionError(f"{name}: next_frame_stack must return shape (1, 4, 84, 84), got {shape}; "
                                 "concatenate along dim=1, the frame axis")
        if not tensors_equal(stack, previous):
            raise AssertionError(f"{name}: next_frame_stack changed the previous stack in place; the replay "
                                 "memory still holds it as the observation, so build a new tensor")
        got, want = new[0].numpy(), expected[t]
        if not equal(got, want):
            if equal(got, expected[t - 1]):
                raise AssertionError(f"{name}: after step {t} the stack is the previous one; drop its oldest frame "
                                     "(stack[:, 1:]) and append the new frame")
            if equal(got[0], frame) and equal(got[1:], expected[t - 1][:-1]):
                raise AssertionError(f"{name}: the newest frame is put first; it goes last (index -1), the "
                                     "oldest drops out at index 0")
            if all(equal(slot, frame) for slot in got):
                raise AssertionError(f"{name}: every slot of the stack holds the new frame, one frame repeated: the "
                                     "network cannot see motion; keep the previous stack's newest k-1 frames "
                                     "(stack[:, 1:]) and append the new one")
            if equal(got[:-1], expected[t - 1][:-1]):
                raise AssertionError(f"{name}: it keeps the first k-1 frames and overwrites the newest; drop the "
                                     "oldest (stack[:, 1:]) and append the new frame")
            raise AssertionError(f"{name}: after step {t} the stack differs from gymnasium's FrameStackObservation")
        stack = new
    passed(name, "the same stacks as gymnasium's FrameStackObservation on 12 Pong steps")


EXPECTED_SHAPES = [("Conv2d", (32, 20, 20), "32 filters of 8x8, stride 4"),
                   ("Conv2d", (64, 9, 9), "64 filters of 4x4, stride 2"),
                   ("Conv2d", (64, 7, 7), "64 filters of 3x3, stride 1"),
                   ("Linear", (512,), "3136 -> 512, after flattening 64 x 7 x 7"),
                   ("Linear", (6,), "512 -> n_actions")]


def nature_cnn(network_class, seed: int = 0) -> None:
    """Check a ``network_class(n_actions)``: the Nature DQN layers, their output shapes, uint8 scaling."""
    name = "NatureCNN"
    torch.manual_seed(seed)
    network = run_student(network_class, 6)
    layers = [(n, m) for n, m in network.named_modules() if isinstance(m, (nn.Conv2d, nn.Linear))]
    kinds = [type(m).__name__ for _, m in layers]
    if kinds != [kind for kind, _, _ in EXPECTED_SHAPES]:
        raise AssertionError(f"{name}: expected three Conv2d then two Linear layers (Mnih et al. 2015), "
                             f"found {kinds}")
    inputs, outputs = {}, {}  # each layer's, copied: an in-place ReLU after a layer would change its output
    hooks = [m.register_forward_pre_hook(lambda module, args, n=n: inputs.__setitem__(n, args[0].detach().clone()))
             for n, m in layers]
    hooks += [m.register_forward_hook(lambda module, args, out, n=n: outputs.__setitem__(n, out.detach().clone()))
              for n, m in layers]
    frames = torch.randint(0, 256, (2, STACK, 84, 84), dtype=torch.uint8, generator=torch.Generator().manual_seed(seed))
    try:
        q_values = run_student(network, frames)
    finally:
        for hook in hooks:
            hook.remove()
    for (layer_name, _), (kind, shape, what) in zip(layers, EXPECTED_SHAPES):
        got = tuple(outputs[layer_name].shape[1:]) if layer_name in outputs else None
        if got != shape:
            raise AssertionError(f"{name}: layer {layer_name!r} ({kind}) outputs {got}, expected {shape}: {what}")
    if not isinstance(q_values, torch.Tensor) or tuple(q_values.shape) != (2, 6):
        raise AssertionError(f"{name}: the network must return (batch, n_actions) = (2, 6)")
    first_input = inputs[layers[0][0]]
    if not first_input.is_floating_point() or first_input.max() > 1.0:
        raise AssertionError(f"{name}: uint8 frames must be scaled to [0, 1] inside the network (frames / 255), so "
                             "the replay memory can keep them as uint8")
    for (previous, module), (following, _) in pairwise(layers):
        if not tensors_close(inputs[following].flatten(start_dim=1), torch.relu(outputs[previous]).flatten(start_dim=1),
                             atol=1e-6):
            raise AssertionError(f"{name}: layer {previous!r} ({type(module).__name__}) is not followed by a ReLU "
                                 f"(the input of {following!r} is not ReLU of its output); put a ReLU after each "
                                 "convolution and after the 512-unit layer")
    if not tensors_equal(q_values.detach(), outputs[layers[-1][0]]):
        raise AssertionError(f"{name}: return the last layer's output as it is, the Q-values, which can be negative: "
                             "no ReLU (or anything else) after it")
    n_parameters = sum(p.numel() for p in network.parameters())
    nature = ((4 * 32 * 8 * 8 + 32) + (32 * 64 * 4 * 4 + 64) + (64 * 64 * 3 * 3 + 64) + (3136 * 512 + 512)
              + (512 * 6 + 6))
    if n_parameters != nature:
        raise AssertionError(f"{name}: {n_parameters:,} parameters; the Nature network for 6 actions has {nature:,}")
    passed(name, "32x8s4, 64x4s2, 64x3s1, 3136 -> 512 -> n_actions, uint8 scaled inside")


@functools.cache  # a check run again (its hidden part, a second try) replays the same games: play them once
def stored_pong_rollout(seed: int, episodes: int = 4, episode_frames: int = 120, capacity: int = 64):
    """A seeded random Pong rollout through a small ``FrameReplayBuffer`` (short episodes, a wrapped ring).

    Returns the buffer, the absolute indices of the newest frames of the transitions
    it still holds, their episodes' first frames, and gymnasium's
    ``(observation, next_observation)`` stacks of those transitions, all read-only.
    """
    env = make_atari("ALE/Pong-v5", stack_size=STACK, max_episode_steps=episode_frames)  # 4 frames per step
    buffer = frame_buffers.FrameReplayBuffer(capacity, stack_size=STACK)
    rng, stacks = np.random.default_rng(seed), {}
    for episode in range(episodes):
        observation, done = env.reset(seed=seed + episode)[0], False
        while not done:
            action = int(rng.integers(env.action_space.n))
            next_observation, reward, terminated, truncated, _ = env.step(action)
            buffer.add(observation, action, reward, next_observation, terminated, truncated)
            stacks[buffer.frames_written - 1] = (observation, next_observation)
            observation, done = next_observation, terminated or truncated
    oldest = buffer.frames_written - capacity  # frames before it have been overwritten by the ring
    held = [t for t in stacks if t >= oldest and max(t - STACK, buffer.episode_start[t % capacity]) >= oldest]
    newest = np.array(held)
    starts = buffer.episode_start[newest % capacity]
    expected = [stacks[t] for t in newest]
    for array in [buffer.frames, newest, starts, *(stack for pair in expected for stack in pair)]:
        array.flags.writeable = False  # shared by every call: no caller may change them
    return buffer, newest, starts, expected


def stack_window(student, seed: int = 0) -> None:
    """Check ``stack_window(newest, episode_start, k) -> (batch, k + 1)`` frame indices on a real Pong buffer."""
    name = "stack_window"
    buffer, newest, starts, expected_stacks = stored_pong_rollout(seed)
    window = run_student(student, newest.copy(), starts.copy(), STACK)
    if not isinstance(window, np.ndarray) or window.shape != (len(newest), STACK + 1):
        shape = window.shape if isinstance(window, np.ndarray) else type(window).__name__
        raise AssertionError(f"{name}: return an array of shape (batch, k + 1) = {(len(newest), STACK + 1)}, got "
                             f"{shape}: k frames for the observation and one more, the newest, for the next one")
    key = answer("atari.stack_window", seed=seed)
    expect(window, key["expected"], what=name, mistakes=key["mistakes"])
    frames = buffer.frames[window % buffer.capacity]
    for (observation, next_observation), rebuilt in zip(expected_stacks, frames):
        if not (equal(rebuilt[:-1], observation) and equal(rebuilt[1:], next_observation)):
            raise AssertionError(f"{name}: the rebuilt stacks differ from gymnasium's FrameStackObservation")
    episode_starts = int(np.sum(newest - STACK < starts))
    passed(name, f"{len(newest)} stored Pong transitions rebuilt exactly as gymnasium's stacks, "
                 f"{episode_starts} of them padded at an episode's start")
