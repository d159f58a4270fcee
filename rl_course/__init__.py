"""rl_course: what the notebooks need that is not the lesson itself."""

import os

# pygame (used by gymnasium's renderers) opens an audio device on import; there is none headless.
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

from rl_course import checks as check  # noqa: E402
from rl_course.budget import Budget, budget  # noqa: E402
from rl_course.seeding import seed_env, seed_everything  # noqa: E402

__all__ = ["Budget", "budget", "check", "seed_env", "seed_everything"]
