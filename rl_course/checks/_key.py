"""The answer key: what the reference solution, and each known mistake, gives on a check's inputs.

A check builds its inputs from its parameters (a seed, a size), calls
``answer("module.check", seed=..., ...)`` for the values to compare the
student's with, and runs the student's function on the same inputs. In the
instructor edition ``rl_course.instructor.key`` computes those values: it holds
the reference solutions and the formulas of the mistakes, so the student
edition does not ship it. There ``answer`` reads the values the release
recorded (``recorded_key.pkl``) for the parameters its visible checks use.
"""

from __future__ import annotations

import importlib
import pickle
from contextlib import contextmanager
from pathlib import Path

RECORDED_KEY = Path(__file__).with_name("recorded_key.pkl")
# the edition is told by the files of the rl_course imported, not by what an import can find elsewhere
KEY_FOLDER = Path(__file__).resolve().parents[1] / "instructor" / "key"
_recorded: dict | None = None  # the student edition's recorded answers, loaded once
_recording: dict | None = None  # inside ``recording()``: the answers given so far


class MissingAnswer(LookupError):
    """The student edition has no recorded answer for these parameters."""


def entry(check: str, parameters: dict) -> tuple:
    """The key of one answer: the check's name and its parameters, in a fixed order."""
    return (check, tuple(sorted(parameters.items())))


def answer(check: str, **parameters):
    """The answer key's values for ``check`` (``"module.function"`` of ``rl_course.instructor.key``) on
    ``parameters``."""
    module, function = check.split(".")
    if not KEY_FOLDER.is_dir():  # the student edition: no solutions, their recorded values
        return _recorded_answer(check, parameters)
    values = getattr(importlib.import_module(f"rl_course.instructor.key.{module}"), function)(**parameters)
    if _recording is not None:
        _recording[entry(check, parameters)] = values
    return values


def _recorded_answer(check: str, parameters: dict):
    global _recorded
    if _recorded is None:
        _recorded = pickle.loads(RECORDED_KEY.read_bytes())
    try:
        return _recorded[entry(check, parameters)]
    except KeyError:
        known = sorted(str(dict(p)) for name, p in _recorded if name == check)
        raise MissingAnswer(f"{check}: this edition's checks carry answers for {', '.join(known) or 'no inputs'}, "
                            f"not for {parameters}; call the check with the arguments the notebook gives it") from None


@contextmanager
def recording():
    """Collect, in the dict it yields, every answer the checks inside the block ask for (the release's key)."""
    global _recording
    _recording = {}
    try:
        yield _recording
    finally:
        _recording = None
