"""Replay buffers and frame stacks: what is sampled is what the agent saw."""

import signal
from contextlib import contextmanager

import gymnasium as gym
import numpy as np
import pytest
import torch

from rl_course.buffers import ReplayBuffer
from rl_course.envs import CarRacingPreprocessing, make_atari
from rl_course.frame_buffers import FrameReplayBuffer, random_shift
from rl_course.instructor.bench.buffers import FrameStack
from rl_course.network_blocks import frames_to_unit_range


# ----------------------------------------------------------------- vector buffer
def test_replay_buffer_wraps_around_and_keeps_dtypes():
    buffer = ReplayBuffer(5, (2,), observation_dtype=np.uint8)
    for t in range(8):
        buffer.add(np.full(2, t), t, float(t), np.full(2, t + 1), t == 7, t == 3)
    assert len(buffer) == 5
    batch = buffer.sample(64, np.random.default_rng(0))
    assert batch.observations.dtype == torch.uint8 and batch.actions.dtype == torch.int64
    actions = set(batch.actions.tolist())
    assert actions == {3, 4, 5, 6, 7}  # the three oldest were overwritten
    for obs, action, reward, next_obs, terminated, truncated in zip(*vars(batch).values()):
        assert obs.tolist() == [action] * 2 and next_obs.tolist() == [action + 1] * 2 and reward == action
        assert terminated == (action == 7) and truncated == (action == 3)


def test_replay_buffer_refuses_wrong_shapes_and_empty_sampling():
    buffer = ReplayBuffer(4, (3,), action_shape=(2,), action_dtype=np.float32)
    with pytest.raises(ValueError, match=r"observations must have shape \(3,\)"):
        buffer.add(np.zeros(4), np.zeros(2), 0.0, np.zeros(4), False, False)
    with pytest.raises(ValueError, match=r"actions must have shape \(2,\)"):
        buffer.add(np.zeros(3), 0, 0.0, np.zeros(3), False, False)
    with pytest.raises(ValueError, match="empty buffer"):
        buffer.sample(1, np.random.default_rng(0))


def test_a_buffer_larger_than_memory_is_refused_before_allocation():
    with pytest.raises(MemoryError, match="lower its capacity"):
        ReplayBuffer(10**9, (84, 84, 4), observation_dtype=np.float32)
    with pytest.raises(MemoryError, match="FrameReplayBuffer"):
        FrameReplayBuffer(10**8, (840, 840))


def test_replay_buffer_state_round_trips():
    buffer = ReplayBuffer(4, (1,))
    for t in range(6):
        buffer.add([t], t, 1.0, [t + 1], False, False)
    restored = ReplayBuffer(4, (1,))
    restored.load_state_dict(buffer.state_dict())
    assert all(np.array_equal(a, b) for a, b in zip(buffer.state_dict().values(), restored.state_dict().values()))
    with pytest.raises(ValueError, match="built otherwise: capacity 4 there, 8 here"):
        ReplayBuffer(8, (1,)).load_state_dict(buffer.state_dict())


# ----------------------------------------------------------------- frame stack
def test_frame_stack_pads_with_the_reset_frame_and_shifts():
    stack = FrameStack(3)
    assert stack.reset(np.full((2, 2), 1)).tolist() == [[[1, 1]] * 2] * 3
    stacked = stack.step(np.full((2, 2), 2))
    assert stacked[:, 0, 0].tolist() == [1, 1, 2]
    with pytest.raises(ValueError, match=r"frames must have shape \(2, 2\)"):
        stack.step(np.zeros((3, 3)))
    with pytest.raises(RuntimeError, match="call reset"):
        FrameStack(2).step(np.zeros((2, 2)))


# ----------------------------------------------------------------- frame buffer on real rollouts
def rollout(env, steps, seed):
    """Yield (obs_stack, action, reward, next_stack, terminated, truncated) from gymnasium's frame stack."""
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    observation, _ = env.reset(seed=seed)
    for _ in range(steps):
        action = env.action_space.sample()
        next_observation, reward, terminated, truncated, _ = env.step(action)
        yield observation, action, reward, next_observation, terminated, truncated
        observation = env.reset(seed=int(rng.integers(1000)))[0] if terminated or truncated else next_observation


def pong(stack):
    return gym.wrappers.TimeLimit(make_atari("ALE/Pong-v5", stack_size=stack), max_episode_steps=23)


def carracing(stack):
    env = gym.wrappers.TimeLimit(CarRacingPreprocessing(gym.make("CarRacing-v3"), action_repeat=2),
                                 max_episode_steps=17)
    return gym.wrappers.FrameStackObservation(env, stack)


@pytest.mark.parametrize("make", [pong, carracing], ids=["Pong", "CarRacing"])
def test_frame_buffer_rebuilds_gymnasiums_stacks_across_episode_ends_and_wrap_around(make):
    stack_size, capacity, steps = 4, 50, 140  # ~7 episodes; the ring wraps almost three times
    env = make(stack_size)
    buffer = FrameReplayBuffer(capacity, env.observation_space.shape[1:], stack_size)
    seen = {}
    for t, (obs, _, reward, next_obs, terminated, truncated) in enumerate(rollout(env, steps, seed=1)):
        buffer.add(obs, t, reward, next_obs, terminated, truncated)  # the step number as action identifies it
        seen[t] = (obs, next_obs, terminated, truncated)
    batch = buffer.sample(2000, np.random.default_rng(0))
    sampled = set(batch.actions.tolist())
    oldest_in_ring = buffer.frames_written - capacity
    assert len(sampled) > 30 and min(sampled) > steps - capacity - 1
    for i, t in enumerate(batch.actions.tolist()):
        obs, next_obs, terminated, truncated = seen[t]
        assert np.array_equal(batch.observations[i].numpy(), obs), f"observation stack of step {t}"
        assert np.array_equal(batch.next_observations[i].numpy(), next_obs), f"next stack of step {t}"
        assert batch.terminated[i] == terminated and batch.truncated[i] == truncated
    assert oldest_in_ring > 0


def test_frame_buffer_matches_the_acting_frame_stack():
    env = make_atari("ALE/Pong-v5")
    stack, buffer = FrameStack(4), FrameReplayBuffer(100, (84, 84), 4)
    obs = stack.reset(env.reset(seed=0)[0])
    expected = []
    for t in range(30):
        frame, reward, terminated, truncated, _ = env.step(t % 6)
        next_obs = stack.step(frame)
        buffer.add(obs, t, reward, next_obs, terminated, truncated)
        expected.append((obs, next_obs))
        obs = next_obs
    batch = buffer.sample(100, np.random.default_rng(1))
    for i, t in enumerate(batch.actions.tolist()):
        assert np.array_equal(batch.observations[i].numpy(), expected[t][0])
        assert np.array_equal(batch.next_observations[i].numpy(), expected[t][1])


@pytest.mark.parametrize("n_step", [1, 3])
def test_a_sampled_batch_is_scaled_into_the_channels_last_layout_and_one_observation_stays_as_it_is(n_step):
    buffer = FrameReplayBuffer(50, (84, 84), 4, n_step=n_step)
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 256, (4, 84, 84), dtype=np.uint8)
    for t in range(20):
        next_obs = np.concatenate([obs[1:], rng.integers(0, 256, (1, 84, 84), dtype=np.uint8)])
        buffer.add(obs, t % 6, 1.0, next_obs, False, False)
        obs = next_obs
    batch = buffer.sample(8, rng)
    for stacks in (batch.observations, batch.next_observations):
        assert stacks.shape == (8, 4, 84, 84) and stacks.dtype == torch.uint8
        scaled = frames_to_unit_range(stacks)
        assert scaled.is_contiguous(memory_format=torch.channels_last) and torch.equal(scaled, stacks.float() / 255)
    if n_step == 1:  # the two stacks share the frames they have in common: one gather, no copy
        assert batch.observations.data_ptr() + 84 * 84 == batch.next_observations.data_ptr()
    single = frames_to_unit_range(torch.from_numpy(obs).unsqueeze(0))
    assert single.is_contiguous()


def test_frame_buffer_memory_is_one_frame_per_transition():
    buffer = FrameReplayBuffer(100_000, (84, 84), 4)
    assert buffer.nbytes / buffer.capacity <= 1.1 * 84 * 84


def test_frame_buffer_refuses_stacks_of_the_wrong_shape():
    buffer = FrameReplayBuffer(10, (84, 84), 4)
    with pytest.raises(ValueError, match=r"frame stacks of shape \(4, 84, 84\)"):
        buffer.add(np.zeros((84, 84, 4)), 0, 0.0, np.zeros((84, 84, 4)), False, False)


def test_frame_buffer_state_round_trips():
    buffer = FrameReplayBuffer(10, (2, 2), 2)
    obs = np.zeros((2, 2, 2), dtype=np.uint8)
    for t in range(13):
        next_obs = np.stack([obs[-1], np.full((2, 2), t + 1)])
        buffer.add(obs, t, 0.0, next_obs, t % 5 == 4, False)
        obs = next_obs
    restored = FrameReplayBuffer(10, (2, 2), 2)
    restored.load_state_dict(buffer.state_dict())
    a, b = buffer.sample(16, np.random.default_rng(3)), restored.sample(16, np.random.default_rng(3))
    assert all(torch.equal(x, y) for x, y in zip(vars(a).values(), vars(b).values()))


def test_an_episode_cut_by_the_end_of_training_is_not_continued_by_the_next():
    buffer = FrameReplayBuffer(20, (1, 1), 2)
    frame = lambda v: np.full((1, 1), v, dtype=np.uint8)
    buffer.add(np.stack([frame(1), frame(1)]), 0, 0.0, np.stack([frame(1), frame(2)]), False, False)
    buffer.truncate_last_episode()
    buffer.add(np.stack([frame(7), frame(7)]), 1, 0.0, np.stack([frame(7), frame(8)]), False, False)
    batch = buffer.sample(50, np.random.default_rng(0))
    for action, obs, truncated in zip(batch.actions.tolist(), batch.observations, batch.truncated.tolist()):
        assert obs.flatten().tolist() == ([1, 1] if action == 0 else [7, 7])
        assert truncated == (action == 0)


def n_step_reference(seen, t, n, gamma):
    """The n-step sample of step t from the list of stored transitions, or None where it may not be sampled."""
    total, discount = 0.0, 1.0
    for j in range(n):
        if t + j >= len(seen):
            return None  # the window reaches past the newest write
        _obs, reward, next_obs, terminated, truncated = seen[t + j]
        total += discount * reward
        discount *= gamma
        if terminated:
            return seen[t][0], total, next_obs, 1.0, float(truncated)
        if truncated:
            return (seen[t][0], total, next_obs, 0.0, 1.0) if j == n - 1 else None
    return seen[t][0], total, next_obs, 0.0, 0.0


def test_n_step_samples_sum_discounted_rewards_up_to_the_episode_end_and_skip_cut_windows():
    n, gamma, capacity, stack_size = 3, 0.9, 40, 2
    buffer = FrameReplayBuffer(capacity, (1, 1), stack_size, n_step=n, gamma=gamma)
    one_step = FrameReplayBuffer(capacity, (1, 1), stack_size)  # the same data: which transitions the ring holds
    rng = np.random.default_rng(4)
    seen, frame, value = [], None, 0
    for t in range(120):  # episodes of 1 to 8 steps ending by termination or by the time limit, the ring wraps
        if frame is None:
            value += 1
            frame = np.full((1, 1), value % 256, dtype=np.uint8)
            obs = np.stack([frame] * stack_size)
        value += 1
        next_obs = np.concatenate([obs[1:], np.full((1, 1, 1), value % 256, dtype=np.uint8)])
        end = rng.random() < 0.2
        terminated, truncated = end and rng.random() < 0.6, end and rng.random() < 0.5
        reward = float(rng.integers(-2, 3))
        buffer.add(obs, t, reward, next_obs, terminated, truncated)
        one_step.add(obs, t, reward, next_obs, terminated, truncated)
        seen.append((obs, reward, next_obs, float(terminated), float(truncated)))
        obs, frame = next_obs, None if terminated or truncated else frame
    batch = buffer.sample(3000, np.random.default_rng(0))
    sampled = set(batch.actions.tolist())
    held = set(one_step.sample(3000, np.random.default_rng(0)).actions.tolist())
    allowed = {t for t in held if n_step_reference(seen, t, n, gamma)}
    assert sampled == allowed and len(allowed) < len(held)  # some windows were cut, and are never sampled
    for i, t in enumerate(batch.actions.tolist()):
        obs, total, next_obs, terminated, truncated = n_step_reference(seen, t, n, gamma)
        assert np.array_equal(batch.observations[i].numpy(), obs), f"observation of step {t}"
        assert batch.rewards[i].item() == pytest.approx(total, abs=1e-5), f"reward sum of step {t}"
        assert np.array_equal(batch.next_observations[i].numpy(), next_obs), f"next observation of step {t}"
        assert (batch.terminated[i].item(), batch.truncated[i].item()) == (terminated, truncated)


@pytest.mark.parametrize("n_step", [0, 40])
def test_an_n_step_outside_the_ring_is_refused(n_step):
    with pytest.raises(ValueError, match="n_step is the number of rewards"):
        FrameReplayBuffer(40, (1, 1), 2, n_step=n_step)


def add_steps(buffer, count, stack_size=2, end_with=None, first_action=0):
    """``count`` transitions of one episode of 1x1 frames, the last one ending it by ``end_with``;
    the actions count from ``first_action``."""
    obs = np.zeros((stack_size, 1, 1), dtype=np.uint8)
    for t in range(count):
        next_obs = np.concatenate([obs[1:], np.full((1, 1, 1), t + 1, dtype=np.uint8)])
        last = t == count - 1
        buffer.add(obs, first_action + t, 1.0, next_obs, last and end_with == "terminated",
                   last and end_with == "truncated")
        obs = next_obs


@contextmanager
def finished_within(seconds):
    """Fail, instead of hanging, when the block runs longer than ``seconds``."""
    def stop(*_):
        raise TimeoutError(f"still running after {seconds} s")
    previous = signal.signal(signal.SIGALRM, stop)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def test_n_step_sampling_before_any_window_is_complete_is_a_clear_error():
    buffer = FrameReplayBuffer(40, (1, 1), 2, n_step=3)
    add_steps(buffer, 2)  # an episode still running: no 3-step window is written yet
    with finished_within(10), pytest.raises(ValueError, match="none of the 2 transitions held can be sampled yet"):
        buffer.sample(8, np.random.default_rng(0))
    cut = FrameReplayBuffer(40, (1, 1), 2, n_step=3)
    add_steps(cut, 2, end_with="truncated")  # windows cut by the time limit are never sampled either
    with finished_within(10), pytest.raises(ValueError, match="an n-step sample needs its 3 steps written"):
        cut.sample(8, np.random.default_rng(0))


def test_a_buffer_with_few_sampleable_transitions_still_samples_only_those():
    """So few are sampleable that redrawing gives up: the batch is drawn from the list of those that are."""
    buffer = FrameReplayBuffer(5000, (1, 1), 2, n_step=3)
    add_steps(buffer, 3, end_with="terminated")  # whole windows: its 3 transitions (actions 0, 1, 2)
    for _ in range(1000):
        add_steps(buffer, 2, end_with="truncated", first_action=10)  # windows cut by the time limit: never sampled
    with finished_within(10):
        batch = buffer.sample(64, np.random.default_rng(1))
    assert set(batch.actions.tolist()) == {0, 1, 2} and batch.rewards.shape == (64,)


def test_a_memory_of_discrete_actions_refuses_a_continuous_action_instead_of_truncating_it():
    for memory, observation in [(ReplayBuffer(4, (3,), (2,)), np.zeros(3)),
                                (FrameReplayBuffer(10, (2, 2), 2, action_shape=(2,)), np.zeros((2, 2, 2)))]:
        with pytest.raises(TypeError, match=r"build it with action_dtype=np\.float32"):
            memory.add(observation, np.array([0.7, -0.3], dtype=np.float32), 1.0, observation, False, False)
        assert len(memory) == 0
        memory.add(observation, np.array([1, 0]), 1.0, observation, False, False)  # discrete actions still go in
        assert len(memory) == 1


def test_a_saved_memory_built_otherwise_is_refused_naming_each_difference():
    saved = FrameReplayBuffer(10, (2, 2), 2, n_step=3, gamma=0.9)
    saved.add(np.zeros((2, 2, 2)), 1, 1.0, np.ones((2, 2, 2)), False, False)
    fresh = FrameReplayBuffer(10, (2, 2), 2, n_step=1, gamma=0.99)
    with pytest.raises(ValueError, match=r"n_step 3 there, 1 here; gamma 0.9 there, 0.99 here"):
        fresh.load_state_dict(saved.state_dict())
    assert len(fresh) == 0 and fresh.n_step == 1  # left as it was
    FrameReplayBuffer(10, (2, 2), 2, n_step=3, gamma=0.9).load_state_dict(saved.state_dict())


def test_a_memory_s_checkpoint_holds_its_declared_settings_and_state_and_nothing_undeclared():
    for memory in (ReplayBuffer(4, (2,)), FrameReplayBuffer(10, (2, 2), 2)):
        declared = {*memory.SETTINGS, *memory.STATE}
        assert set(memory.state_dict()) == declared == set(vars(memory)) - {"device"}, type(memory).__name__


def test_a_random_shift_moves_each_stack_as_one_and_repeats_the_edges():
    frames = torch.zeros((64, 2, 9, 9), dtype=torch.uint8)
    frames[:, :, 4, 4] = 200  # a dot in the middle of every frame
    frames[:, 1, 0, :] = 7  # and the second frame's top row
    shifted = random_shift(frames, 2, np.random.default_rng(0))
    assert shifted.shape == frames.shape and shifted.dtype == torch.uint8
    dots = [(shifted[row, 0] == 200).nonzero().tolist() for row in range(64)]
    assert all(len(dot) == 1 for dot in dots)  # the dot moved, whole
    offsets = {(r - 4, c - 4) for [[r, c]] in dots}
    assert offsets <= {(dr, dc) for dr in range(-2, 3) for dc in range(-2, 3)} and len(offsets) > 10
    for row, [[r, c]] in enumerate(dots):
        assert shifted[row, 1, r, c] == 200  # both frames of a stack by the same offset
        if r < 4:  # moved up: the top row is gone; moved down: it is repeated into the rows above it
            assert not (shifted[row, 1] == 7).any()
        else:
            assert (shifted[row, 1, : r - 4 + 1] == 7).all() and not (shifted[row, 1, r - 4 + 1] == 7).any()


def test_a_shifting_memory_samples_shifted_stacks_and_refuses_a_shift_as_large_as_the_frame():
    memory = FrameReplayBuffer(50, (8, 8), 2, action_shape=(1,), action_dtype=np.float32, shift=2)
    rng = np.random.default_rng(0)
    for t in range(20):
        memory.add(rng.integers(0, 255, (2, 8, 8)), np.zeros(1, np.float32), 0.0, rng.integers(0, 255, (2, 8, 8)),
                   False, t % 10 == 9)
    batch = memory.sample(32, np.random.default_rng(1))
    assert batch.observations.shape == (32, 2, 8, 8) and batch.observations.dtype == torch.uint8
    plain = FrameReplayBuffer(50, (8, 8), 2, action_shape=(1,), action_dtype=np.float32)
    plain.load_state_dict({**memory.state_dict(), "shift": 0})
    unshifted = plain.sample(32, np.random.default_rng(1))
    assert not torch.equal(batch.observations, unshifted.observations)
    with pytest.raises(ValueError, match="shift is the most pixels a sampled frame moves"):
        FrameReplayBuffer(50, (8, 8), 2, shift=8)
