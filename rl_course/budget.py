"""Training budgets: quick for tests, lab for a lab session, homework for a longer run of one's own, full for the
course's own runs.

A notebook asks for a training length once, in its setup cell::

    BUDGET = rl_course.budget()
    N_EPISODES = BUDGET.pick(quick=200, lab=5_000, full=20_000)

The environment variable ``RL_COURSE_BUDGET`` selects the budget:

- ``quick``: every code path in seconds; ``pytest`` sets it unless it is already
  set (see ``notebooks/conftest.py``), so ``pytest --nbval`` takes minutes;
- ``lab``, the default: each notebook's own trainings and experiments take at
  most 20 minutes of a 2-core laptop CPU, and show learning;
- ``homework``: opt-in, where a notebook offers it (05, 06): the run that reaches the graded agent test's baseline,
  checkpointed as it goes, so that running its cell again continues it; elsewhere the lab budget;
- ``full``: the course's long runs, hours for notebooks 05 and 07 (the shipped runs themselves in 01, 02, 04,
  05 and 07; in 03 and 06 longer runs than the lab's, shorter than the shipped ones).

A notebook whose full runs already fit the lab's 20 minutes gives no ``lab``
value: there the lab budget is the full one.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

ENV_VAR = "RL_COURSE_BUDGET"
BUDGETS = ("quick", "lab", "homework", "full")
DEFAULT = "lab"


@dataclass(frozen=True)
class Budget:
    """Which training budget this run uses: ``"quick"``, ``"lab"``, ``"homework"`` or ``"full"``."""

    name: str

    def __post_init__(self) -> None:
        if self.name not in BUDGETS:
            raise ValueError(f"{ENV_VAR} must be one of {', '.join(map(repr, BUDGETS))}, got {self.name!r}; "
                             f"set it with e.g. `export {ENV_VAR}=quick`.")

    def pick(self, *, quick, full, lab=None, homework=None):
        """The value for this budget: ``quick``, ``lab`` (``full`` when not given), ``homework`` (the lab's when
        not given) or ``full``."""
        if self.name == "quick":
            return quick
        if self.name == "homework" and homework is not None:
            return homework
        if self.name in ("lab", "homework") and lab is not None:
            return lab
        return full

    def announce(self, what: str, steps: int, entry: dict) -> None:
        """Say how long a training cell will take, before it starts.

        At the lab budget the rate is the one measured there, the entry's ``lab_timing``
        (``{"steps", "seconds", "hardware", "measured"}``: the whole notebook at the lab budget,
        timed, its trainings' steps over its seconds, so a little slower than the trainings alone); at the
        homework budget, that of the entry's ``homework`` runs (``bench homework``, evaluations included).
        Otherwise, or where none was measured, it is the rate of the shipped run of the same agent,
        ``entry`` (its registry entry: steps, wall time and hardware, evaluations included). The
        progress bar then shows this machine's.

        Args:
            what: the cell's training, in the reader's words ("section 5's run, stopped and resumed").
            steps: the environment steps it takes in all, at this budget.
            entry: the registry entry (``rl_course.pretrained.entry_of``) whose runs measured the rate.
        """
        timing = entry.get("lab_timing") if self.name == "lab" else None
        homework = entry.get("homework") if self.name == "homework" else None
        if timing:
            rate, source = timing["steps"] / timing["seconds"], f"the lab budget's rate on {timing['hardware']}"
        elif homework:
            steps_run = sum(run["evaluations"][-1][0] for run in homework["runs"])
            rate = steps_run / sum(60 * run["wall_minutes"] for run in homework["runs"])
            source = f"the homework runs' rate on {homework['hardware']}"
        else:
            rate, source = entry["steps"] / entry["wall_time_s"], f"the shipped run's rate on {entry['hardware']}"
        minutes = steps / rate / 60
        length = f"about {minutes:.0f} min" if minutes >= 1 else "under a minute"
        print(f"{what}: {steps:,} steps at the {self.name} budget, {length} at {rate:,.0f} steps/s ({source})")


def budget() -> Budget:
    """The budget selected by ``RL_COURSE_BUDGET`` (default: ``lab``)."""
    return Budget(os.environ.get(ENV_VAR, DEFAULT).strip().lower())
