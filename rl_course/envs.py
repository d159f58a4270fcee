"""Environment helpers: wrappers that turn one environment into what a lesson needs.

The makers take a custom reward as a wrapper from their callers (``reward_wrapper``), so this module,
below the lessons, imports none: what composes a lesson's reward with an environment sits above both
(:func:`rl_course.pretrained.make_env`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import cv2
import gymnasium as gym
import numpy as np

RewardWrapper = Callable[[gym.Env], gym.Env]


class DiscretizeObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Map a continuous ``Box`` observation to one integer state, by binning each dimension.

    ``edges[i]`` are the inner bin edges of dimension ``i`` (values below the
    first edge fall in bin 0, above the last in bin ``len(edges[i])``), so
    dimension ``i`` has ``len(edges[i]) + 1`` bins and the wrapped environment
    has ``prod(len(e) + 1)`` states: the table grows exponentially with the
    number of dimensions, which is the point notebook 01 ends on.
    """

    def __init__(self, env: gym.Env, edges: Sequence[Sequence[float]]):
        gym.utils.RecordConstructorArgs.__init__(self, edges=edges)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"DiscretizeObservation needs a 1-D Box observation space, got {space}")
        if len(edges) != space.shape[0]:
            raise ValueError(f"give one list of bin edges per observation dimension: the space has "
                             f"{space.shape[0]} dimensions, got {len(edges)} lists")
        self.edges = [np.asarray(e, dtype=np.float64) for e in edges]
        for i, e in enumerate(self.edges):
            if e.ndim != 1 or len(e) == 0 or np.any(np.diff(e) <= 0):
                raise ValueError(f"bin edges of dimension {i} must be a non-empty increasing list, got {e}")
        self.bins_per_dimension = [len(e) + 1 for e in self.edges]
        self.observation_space = gym.spaces.Discrete(int(np.prod(self.bins_per_dimension)))

    def observation(self, observation: np.ndarray) -> int:
        indices = [int(np.searchsorted(e, x, side="right")) for e, x in zip(self.edges, observation)]
        return int(np.ravel_multi_index(indices, self.bins_per_dimension))


def make_atari(env_id: str = "ALE/Pong-v5", stack_size: int | None = None, **make_kwargs) -> gym.Env:
    """An Atari game preprocessed as in the DQN handout (Mnih et al. 2015; Machado et al. 2018).

    84x84 grayscale uint8 frames, an action repeated for 4 frames (max-pooled
    over the last two, against flicker), up to 30 no-op actions after reset
    (varied starts). The emulator's own frame skip is turned off, since the
    wrapper does it. With ``stack_size`` the observations are gymnasium's
    frame stacks ``(k, 84, 84)``; without, single frames (to stack yourself, as notebook 03 does).
    Scaling to [0, 1] happens inside the network, so buffers stay uint8.
    """
    import ale_py  # registers the ALE/ environments with gymnasium

    gym.register_envs(ale_py)
    ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)  # no banner on stderr: notebook outputs stay clean
    env = gym.make(env_id, frameskip=1, **make_kwargs)
    env = gym.wrappers.AtariPreprocessing(env, noop_max=30, frame_skip=4, screen_size=84, grayscale_obs=True)
    return gym.wrappers.FrameStackObservation(env, stack_size) if stack_size else env


def noop_starts(env: gym.Env, seeds: Sequence[int]) -> list[int]:
    """How many no-op actions ``AtariPreprocessing`` plays when ``env`` is reset with each seed.

    Without sticky actions the emulator is deterministic, so for a greedy agent this count
    (1 to 30) is all that tells one game from another: seeds that draw the same count are
    the same game. Counts the emulator's steps during each reset; ``env`` is left as it was.
    """
    try:
        env.get_wrapper_attr("noop_max")  # an attribute of AtariPreprocessing, wherever it sits in the wrappers
    except AttributeError:
        raise ValueError("noop_starts needs an env built by make_atari: this one has no AtariPreprocessing") from None
    emulator, steps = env.unwrapped, []
    emulator_step = emulator.step

    def counted_step(action):
        steps.append(action)
        return emulator_step(action)

    counts = []
    emulator.step = counted_step  # an instance attribute: the class's step is untouched
    try:
        for seed in seeds:
            steps.clear()
            env.reset(seed=seed)
            counts.append(len(steps))
    finally:
        del emulator.step
    return counts


class CarRacingPreprocessing(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """CarRacing's 96x96 RGB frames -> 64x64 grayscale uint8, without the dashboard; optional action repeat.

    The bottom 12 rows are the dashboard (speed, ABS, steering, gyroscope):
    they are cropped, so the network sees the track only. 64x64 (not Atari's
    84x84) because the track is wide and the car is the only small object:
    the convolutions cost about half as much and still see both. With
    ``action_repeat`` > 1 each action is applied that many times and the
    rewards are summed, which shortens the credit-assignment horizon. On the
    course's ``CarRacing`` (``rl_course.car_racing``) the frames inside a
    repeat, which nobody sees, are not drawn. ``frame_size`` 84 gives the Atari networks' input (notebook 03's
    Nature CNN).
    """

    DASHBOARD_ROWS = 12
    FRAME_SIZE = 64

    def __init__(self, env: gym.Env, action_repeat: int = 1, frame_size: int = FRAME_SIZE):
        gym.utils.RecordConstructorArgs.__init__(self, action_repeat=action_repeat, frame_size=frame_size)
        gym.Wrapper.__init__(self, env)
        if env.observation_space.shape != (96, 96, 3):
            raise ValueError(f"CarRacingPreprocessing expects CarRacing's (96, 96, 3) frames, "
                             f"got {env.observation_space.shape}")
        if action_repeat < 1:
            raise ValueError(f"action_repeat must be at least 1, got {action_repeat}")
        if not 16 <= frame_size <= 96:
            raise ValueError(f"frame_size is the side of the square frame, 16 to 96 pixels; got {frame_size}")
        self.action_repeat, self.frame_size = action_repeat, frame_size
        self.observation_space = gym.spaces.Box(0, 255, (frame_size,) * 2, dtype=np.uint8)

    def frame(self, rgb: np.ndarray) -> np.ndarray:
        gray = cv2.cvtColor(rgb[: -self.DASHBOARD_ROWS], cv2.COLOR_RGB2GRAY)
        return cv2.resize(gray, (self.frame_size,) * 2, interpolation=cv2.INTER_AREA)

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        return self.frame(observation), info

    def step(self, action):
        car = self.env.unwrapped
        skips = hasattr(car, "draw_frames")  # the course's CarRacing need not draw what the repeat hides
        total = 0.0
        for repeat in range(self.action_repeat):
            if skips:
                car.draw_frames = repeat == self.action_repeat - 1
            observation, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        if skips:
            car.draw_frames = True
            if car.frame_is_stale:  # the episode ended inside the repeat: its last frame is the one to see
                observation = car.draw_skipped_frame()
        return self.frame(observation), total, terminated, truncated, info




class BrakeLimit(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """CarRacing with the brake capped: the action space's brake runs from 0 to ``max_brake`` (not 1).

    Half the uniform box brakes harder than it accelerates, so random actions
    and a fresh actor (its tanh centred, brake 0.5) leave the car standing; no
    lap needs more than a touch of the brake. Actions are clipped to the new
    box, so a brake above the cap (a rounding error of the actor's squash)
    brakes at the cap.
    """

    def __init__(self, env: gym.Env, max_brake: float):
        gym.utils.RecordConstructorArgs.__init__(self, max_brake=max_brake)
        gym.ActionWrapper.__init__(self, env)
        if not 0 < max_brake <= env.action_space.high[2]:
            raise ValueError(f"max_brake must be in (0, {env.action_space.high[2]}], got {max_brake}")
        high = env.action_space.high.copy()
        high[2] = max_brake
        self.action_space = gym.spaces.Box(env.action_space.low, high, dtype=env.action_space.dtype)

    def action(self, action):
        return np.clip(action, self.action_space.low, self.action_space.high)


def make_carracing(action_repeat: int = 4, stack_size: int = 4, reward_wrapper: RewardWrapper | None = None,
                   max_brake: float | None = None, env_id: str | None = None, frame_size: int = 64,
                   **make_kwargs) -> gym.Env:
    """CarRacing-v3 as the TD3 lab's agent sees it: 64x64 grayscale frames without the dashboard, each
    action repeated ``action_repeat`` times, stacks of ``stack_size`` frames ``(k, 64, 64)`` uint8.

    ``reward_wrapper``: ``env -> env`` with a custom reward to train on, applied per frame, under the action
    repeat (notebook 05's ``GrassPenalty``, say); ``None`` keeps the task's own reward, for evaluation.
    ``max_brake``: ``BrakeLimit``'s cap on the brake; ``None`` keeps the full [0, 1].
    ``env_id``: ``None`` for the course's CarRacing (``rl_course.car_racing``), or gymnasium's own
    ``"CarRacing-v3"``, which draws the same frames, slower. ``continuous=False`` (passed to ``gym.make``) gives
    CarRacing's five discrete actions (nothing, right, left, gas, brake), for DQN; ``frame_size`` 84 the Nature
    CNN's frames.
    """
    if max_brake is not None and make_kwargs.get("continuous") is False:
        raise ValueError("max_brake caps a continuous brake; CarRacing's discrete actions brake at 0.8: "
                         "drop max_brake with continuous=False")
    if env_id is None:
        from rl_course import car_racing  # Box2D: loaded where a car is made, not by the earlier notebooks' imports
        env_id = car_racing.ENV_ID
    env = gym.make(env_id, **make_kwargs)
    if max_brake is not None:
        env = BrakeLimit(env, max_brake)
    if reward_wrapper is not None:
        env = reward_wrapper(env)
    env = CarRacingPreprocessing(env, action_repeat=action_repeat, frame_size=frame_size)
    return gym.wrappers.FrameStackObservation(env, stack_size)


class FailurePenalty(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The reward of a terminating step becomes ``penalty`` (the DQN handout's -1 on failure).

    Only termination is penalised: a truncation (the time limit) is not a failure.
    """

    def __init__(self, env: gym.Env, penalty: float = -1.0):
        gym.utils.RecordConstructorArgs.__init__(self, penalty=penalty)
        gym.Wrapper.__init__(self, env)
        self.penalty = penalty

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, self.penalty if terminated else reward, terminated, truncated, info


class CartPoleShapedReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """CartPole's reward shaped as in the DQN handout: more for an upright pole near the centre.

    r = 0.5 (1 - |x| / 2.4) + 0.5 (1 - |theta| / 12 degrees), in [0, 1] while
    the episode lasts, and -1 on failure. It tells the agent *how* to keep the
    pole up, not only *that* it fell; what it risks is a different optimum
    than the task's own (here both favour a centred, upright pole).
    """

    X_LIMIT, ANGLE_LIMIT = 2.4, 12 * 2 * np.pi / 360  # CartPole's termination thresholds

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        if env.observation_space.shape != (4,):
            raise ValueError(f"CartPoleShapedReward expects CartPole's 4-dimensional state, got "
                             f"{env.observation_space.shape}")

    def step(self, action):
        observation, _, terminated, truncated, info = self.env.step(action)
        x, _, angle, _ = observation
        shaped = 0.5 * (1 - abs(x) / self.X_LIMIT) + 0.5 * (1 - abs(angle) / self.ANGLE_LIMIT)
        return observation, -1.0 if terminated else float(shaped), terminated, truncated, info




def make_bipedal(hardcore: bool = False, reward_wrapper: RewardWrapper | None = None, **make_kwargs) -> gym.Env:
    """BipedalWalker-v3 (``hardcore``: with stumps, pits and stairs); ``reward_wrapper``: ``env -> env`` with a
    custom reward to train on (notebook 06's ``FallPenalty``, say); ``None`` keeps the task's own, for evaluation.
    """
    env = gym.make("BipedalWalker-v3", hardcore=hardcore, **make_kwargs)
    return env if reward_wrapper is None else reward_wrapper(env)
