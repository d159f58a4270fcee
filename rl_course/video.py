"""Record an episode and show it as an animated PNG, which plays wherever the saved notebook is opened.

A notebook output of type ``image/png`` is shown by every viewer (JupyterLab, a repository's web view,
nbviewer, VS Code), trusted or not, and browsers play a PNG's animation frames. An mp4 in a
``<video>`` is about a tenth of the size, but JupyterLab plays it only in a trusted notebook (its
sanitizer strips the ``data:`` source of an untrusted one) and a repository's web view not at all.
"""

from __future__ import annotations

import base64
import io
import tempfile
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import imageio_ffmpeg
import numpy as np
from IPython.display import HTML, Image
from PIL import Image as PILImage

PALETTE_COLORS = 64  # one palette for the whole episode: small files, and the game's flat colours keep sharp edges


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


def encode_animated_png(frames: list[np.ndarray], fps: float = 10) -> bytes:
    """Animated PNG bytes of ``frames`` ``(height, width, 3)`` uint8, looping, ``fps`` frames a second.

    The frames share one palette of :data:`PALETTE_COLORS`, chosen from frames across the whole
    episode, so a colour that shows up late (a score, a finish line) is in it; each frame stores
    only the rectangle that changed since the one before.
    """
    if not frames:
        raise ValueError("encode_animated_png needs at least one frame")
    images = [PILImage.fromarray(np.ascontiguousarray(frame)) for frame in frames]
    samples = images[::max(1, len(images) // 16)]
    sheet = PILImage.new("RGB", (samples[0].width, samples[0].height * len(samples)))
    for row, image in enumerate(samples):
        sheet.paste(image, (0, row * image.height))
    palette = sheet.quantize(PALETTE_COLORS, method=PILImage.Quantize.MEDIANCUT)
    indexed = [image.quantize(palette=palette, dither=PILImage.Dither.NONE) for image in images]
    buffer = io.BytesIO()
    indexed[0].save(buffer, format="PNG", save_all=True, append_images=indexed[1:], duration=1000 / fps, loop=0)
    return buffer.getvalue()


def show_episode(env: gym.Env, policy: Callable, seed: int, fps: float = 10, width: int = 320,
                 max_steps: int | None = None, downscale: int = 1, every: int = 1,
                 as_mp4: bool = False) -> Image | HTML:
    """Record one seeded episode of ``policy`` and show it: the notebook's video cell in one call.

    ``downscale`` keeps every n-th pixel row and column and ``every`` every n-th frame, for a smaller
    file (``fps`` is the playback rate of the frames kept). The default is an animated PNG, which plays
    in every viewer; ``as_mp4`` embeds an mp4 instead, smaller, for a notebook you trust.
    """
    frames = [frame[::downscale, ::downscale] for frame in record_episode(env, policy, seed, max_steps)[::every]]
    if as_mp4:
        return embed_mp4(encode_mp4(frames, fps=fps), width=width)
    return Image(data=encode_animated_png(frames, fps=fps), format="png", width=width)
