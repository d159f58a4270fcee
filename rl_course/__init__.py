"""rl_course: what the notebooks need that is not the lesson itself."""

import os

# pygame draws gymnasium's rgb_array frames; headless, it must not look for a sound card or a screen.
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from rl_course.budget import Budget, budget
from rl_course.devices import default_device
from rl_course.files import run_folder
from rl_course.seeding import seed_everything

__all__ = ["Budget", "budget", "check", "default_device", "run_folder", "seed_everything"]


def __getattr__(name: str):
    """``rl_course.check``, the checks, imported when a notebook first asks for them."""
    if name == "check":
        from rl_course import checks
        return checks
    raise AttributeError(f"module 'rl_course' has no attribute {name!r}")
