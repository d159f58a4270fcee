"""The course's CarRacing draws exactly gymnasium's frames, and the agent sees exactly what it saw before."""

import math

import gymnasium as gym
import numpy as np
import pygame
import pytest

from rl_course import car_racing
from rl_course.envs import CarRacingPreprocessing, make_carracing
from rl_course.lessons.td3_carracing import GrassPenalty


def test_corners_turn_exactly_as_pygame_turns_them():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(500, 2)) * 300
    quarter_turns = [k * math.pi / 2 + d for k in range(-4, 5) for d in (0.0, 3e-7, -3e-7)]
    for angle in [*rng.uniform(-20, 20, 50), *quarter_turns, 1e-9, 2e-6]:
        expected = [tuple(pygame.math.Vector2(*point).rotate_rad(angle)) for point in points.tolist()]
        assert np.array_equal(car_racing.rotate(points, angle), np.array(expected)), angle


def frames_of(env, seed, steps, actions):
    """Observations, rewards and ends of a seeded episode driven by ``actions``, restarted when it ends."""
    observation, _ = env.reset(seed=seed)
    seen = [observation]
    for step in range(steps):
        observation, reward, terminated, truncated, _ = env.step(actions[step])
        seen.append((observation, reward, terminated, truncated))
        if terminated or truncated:
            seen.append(env.reset(seed=seed + 1)[0])
    return seen


def assert_same(ours, theirs):
    assert len(ours) == len(theirs)
    for step, (mine, gymnasiums) in enumerate(zip(ours, theirs)):
        mine, gymnasiums = (mine, gymnasiums) if isinstance(mine, tuple) else ((mine,), (gymnasiums,))
        assert np.array_equal(mine[0], gymnasiums[0]), f"frame {step} differs"
        assert mine[1:] == gymnasiums[1:], f"step {step}: reward and ends {mine[1:]} != {gymnasiums[1:]}"


@pytest.mark.parametrize("seed", [0, 7])
def test_every_frame_is_gymnasiums_pixel_for_pixel(seed):
    """The full 96x96 frames with the dashboard, under random driving that turns the camera every way."""
    actions = np.random.default_rng(seed).uniform([-1, 0, 0], [1, 1, 0.2], size=(80, 3)).astype(np.float32)
    ours, theirs = gym.make(car_racing.ENV_ID), gym.make("CarRacing-v3")
    assert_same(frames_of(ours, seed, 80, actions), frames_of(theirs, seed, 80, actions))


def test_the_agent_sees_what_it_saw_with_gymnasiums_car_racing_through_episode_ends_inside_a_repeat():
    """Action repeat 4, the grass penalty cutting episodes short at any frame of a repeat: the same stacks."""
    rng = np.random.default_rng(3)
    actions = np.concatenate([np.tile([[1.0, 0.6, 0.0]], (13, 1)), rng.uniform([-1, 0, 0], [1, 1, 0.2], size=(7, 3))])
    actions = actions.astype(np.float32)  # full right onto the grass: cut short at step 12, then a new episode

    def preprocessed(env_id, patience):
        env = GrassPenalty(gym.make(env_id), penalty=0.05, patience=patience)
        return gym.wrappers.FrameStackObservation(CarRacingPreprocessing(env, action_repeat=4), 4)
    for patience in (9, 10, 11):  # an episode cut at each frame of a repeat
        ours, theirs = preprocessed(car_racing.ENV_ID, patience), preprocessed("CarRacing-v3", patience)
        ours_seen, theirs_seen = frames_of(ours, 5, 20, actions), frames_of(theirs, 5, 20, actions)
        assert sum(isinstance(item, tuple) and item[3] for item in ours_seen) >= 1  # it was cut short
        assert_same(ours_seen, theirs_seen)


def test_make_carracing_uses_the_course_s_car_racing():
    assert isinstance(make_carracing().unwrapped, car_racing.CarRacing)
