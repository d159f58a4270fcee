"""The README's strip: each shipped agent in action, an animated PNG filmed from its shipped weights.

    python -m rl_course.instructor strip --out docs/images

Each picture is the first game of the entry's recorded test (its seed), filmed on this machine for its
first ``seconds``; the README captions it with the recorded test's mean, which ``tests/test_readme.py``
compares with the registry.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import torch

from rl_course import pretrained
from rl_course.files import atomic_write
from rl_course.video import encode_animated_png, record_episode


@dataclass(frozen=True)
class Shot:
    entry: str
    seconds: float  # of the game, at the environment's own frame rate
    fps: float  # the environment's frames a second, as rendered
    every: int  # keep every n-th frame
    downscale: int  # keep every n-th pixel row and column


SHOTS = (Shot("cartpole-dqn", 8, 50, 2, 3), Shot("pong-dqn", 12, 15, 1, 1), Shot("pendulum-ddpg", 8, 30, 2, 3),
         Shot("carracing-td3", 14, 12.5, 1, 4), Shot("bipedal-td3", 12, 50, 3, 3))


def film(shot: Shot) -> bytes:
    """The animated PNG of ``shot``: the first recorded test game of its entry, its first ``shot.seconds``."""
    run = pretrained.load(shot.entry)
    torch.set_num_threads(run.entry.get("torch_threads", 1))
    seed = pretrained.recorded_test(shot.entry).seeds[0]
    frames = record_episode(run.make_env(render_mode="rgb_array"), run.policy(), seed,
                            max_steps=int(shot.seconds * shot.fps))
    kept = [frame[::shot.downscale, ::shot.downscale] for frame in frames[::shot.every]]
    return encode_animated_png(kept, fps=shot.fps / shot.every)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor strip",
                                     description="Film each shipped agent for the README's strip.")
    parser.add_argument("--out", type=Path, default=Path("docs/images"), help="folder of the pictures (%(default)s)")
    parser.add_argument("entries", nargs="*", default=[shot.entry for shot in SHOTS],
                        help="the entries to film (default: all of the strip's)")
    args = parser.parse_args(argv)
    shots = {shot.entry: shot for shot in SHOTS}
    unknown = [name for name in args.entries if name not in shots]
    if unknown:
        parser.error(f"no shot of {', '.join(unknown)}; the strip films {', '.join(shots)}")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.entries:
        picture = film(shots[name])
        path = args.out / f"{name}.png"
        atomic_write(path, lambda temporary, picture=picture: temporary.write_bytes(picture))
        print(f"wrote {path}: {len(picture) / 1000:.0f} kB")


if __name__ == "__main__":
    main()
