"""Training budgets: a quick one for tests, a full one for real results.

A notebook asks for a training length once, in its setup cell::

    BUDGET = rl_course.budget()
    N_EPISODES = BUDGET.pick(quick=200, full=20_000)

The environment variable ``RL_COURSE_BUDGET`` (``quick`` or ``full``) selects
the budget. ``pytest`` sets it to ``quick`` unless it is already set (see
``notebooks/conftest.py``), so ``pytest --nbval`` runs every code path in
minutes; in Jupyter the default is ``full``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

ENV_VAR = "RL_COURSE_BUDGET"
BUDGETS = ("quick", "full")


@dataclass(frozen=True)
class Budget:
    """Which training budget this run uses: ``"quick"`` or ``"full"``."""

    name: str

    def __post_init__(self) -> None:
        if self.name not in BUDGETS:
            raise ValueError(
                f"{ENV_VAR} must be 'quick' or 'full', got {self.name!r}; "
                f"set it with e.g. `export {ENV_VAR}=quick`."
            )

    @property
    def is_quick(self) -> bool:
        return self.name == "quick"

    def pick(self, *, quick, full):
        """Return ``quick`` under the quick budget, ``full`` otherwise."""
        return quick if self.is_quick else full


def budget() -> Budget:
    """The budget selected by ``RL_COURSE_BUDGET`` (default: ``full``)."""
    return Budget(os.environ.get(ENV_VAR, "full").strip().lower())
