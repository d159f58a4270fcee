"""Schedules: a hyperparameter that changes with the training step."""

from __future__ import annotations


def linear(step: float, start_step: float, end_step: float, start_value: float, end_value: float) -> float:
    """``start_value`` until ``start_step``, then linearly to ``end_value`` at ``end_step``, then ``end_value``.

    For example the learning rate of a whole run (``start_step=0``), or exploration noise that is
    held while the agent discovers the task and decayed over the last part of the run.
    """
    if end_step <= start_step:
        raise ValueError(f"a schedule ends after it starts; got start_step={start_step}, end_step={end_step}")
    progress = min(max((step - start_step) / (end_step - start_step), 0.0), 1.0)
    return start_value + progress * (end_value - start_value)
