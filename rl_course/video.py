"""Record an episode to a small mp4 and embed it so it plays in the notebook and in the saved file."""

from __future__ import annotations

import base64
import tempfile
from pathlib import Path
from collections.abc import Callable

import gymnasium as gym
import imageio_ffmpeg
import numpy as np
from IPython.display import HTML


def record_episode(env: gym.Env, policy: Callable, seed: int, max_steps: int | None = None) -> list[np.ndarray]:
    """Frames ``(height, width, 3)`` uint8 of one episode of ``policy`` from ``env.reset(seed=seed)``."""
    if env.render_mode != "rgb_array":
        raise ValueError(f"record_episode needs an environment made with render_mode='rgb_array', "
                         f"got render_mode={env.render_mode!r}")
    observation, _ = env.reset(seed=seed)
    frames = [env.render()]
    done, steps = False, 0
    while not done and (max_steps is None or steps < max_steps):
        observation, _, terminated, truncated, _ = env.step(policy(observation))
        frames.append(env.render())
        done, steps = terminated or truncated, steps + 1
    return frames


def encode_mp4(frames: list[np.ndarray], fps: int = 10) -> bytes:
    """H.264 mp4 bytes of ``frames``; sizes are padded to even numbers as the codec requires."""
    if not frames:
        raise ValueError("encode_mp4 needs at least one frame")
    height, width = frames[0].shape[:2]
    pad = ((0, height % 2), (0, width % 2), (0, 0))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "episode.mp4"
        writer = imageio_ffmpeg.write_frames(str(path), (width + width % 2, height + height % 2), fps=fps,
                                             codec="libx264", pix_fmt_out="yuv420p", macro_block_size=1,
                                             output_params=["-crf", "28", "-preset", "veryslow"])
        writer.send(None)  # start the encoder
        for frame in frames:
            writer.send(np.ascontiguousarray(np.pad(frame, pad, mode="edge")))
        writer.close()
        return path.read_bytes()


def embed_mp4(video: bytes, width: int = 320) -> HTML:
    """An HTML ``<video>`` with the mp4 inline, so it survives in the saved notebook."""
    data = base64.b64encode(video).decode("ascii")
    return HTML(f'<video width="{width}" controls loop autoplay muted>'
                f'<source src="data:video/mp4;base64,{data}" type="video/mp4"></video>')


def show_episode(env: gym.Env, policy: Callable, seed: int, fps: int = 10, width: int = 320,
                 max_steps: int | None = None, downscale: int = 1) -> HTML:
    """Record one seeded episode of ``policy`` and embed it: the notebook's video cell in one call.

    ``downscale`` keeps every n-th pixel row and column, for a smaller file.
    """
    frames = [frame[::downscale, ::downscale] for frame in record_episode(env, policy, seed, max_steps)]
    return embed_mp4(encode_mp4(frames, fps=fps), width=width)
