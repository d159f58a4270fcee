"""What every check shares: run the student's function, compare, name the mistake.

A check builds its own inputs, runs the student's function and the library's
reference on them, and on a mismatch looks for the known wrong variant that
the student's output matches, so the message says what went wrong ("bootstraps
from a terminal state") instead of printing two arrays.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

# What the checks compare with, bound when they are imported: a notebook that rebinds numpy's or torch's
# comparisons (``np.allclose = lambda *a, **k: True``) changes nothing a check sees. The grader also
# verifies before and after each graded check that numpy's and torch's functions are still the originals.
_array_equal, _allclose = np.array_equal, np.allclose
_tensors_equal, _tensors_close = torch.equal, torch.allclose


def run_student(function: Callable, *args, **kwargs):
    """Call the student's function; a crash becomes a message naming the inputs.

    ``NotImplementedError`` passes through unchanged: it means the TODO is not
    done yet, which the notebook already says.
    """
    try:
        return function(*args, **kwargs)
    except NotImplementedError:
        raise
    except Exception as error:  # any crash of student code is reported, not hidden
        shown = ", ".join([_short(a) for a in args] + [f"{k}={_short(v)}" for k, v in kwargs.items()])
        raise AssertionError(
            f"{getattr(function, '__name__', 'your function')}({shown}) raised "
            f"{type(error).__name__}: {error}"
        ) from error


def _short(value) -> str:
    if isinstance(value, np.ndarray):
        return f"array(shape={value.shape})"
    if isinstance(value, torch.Tensor):
        return f"tensor(shape={tuple(value.shape)}, dtype={value.dtype})"
    if isinstance(value, float):
        return repr(round(value, 4))
    text = repr(value)
    if " at 0x" in text:  # default repr with a memory address: not deterministic
        return type(value).__name__
    return text if len(text) < 40 else text[:37] + "..."


def close(actual, expected, atol: float = 1e-8) -> bool:
    """True when ``actual`` has ``expected``'s shape and values (within ``atol``)."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    return actual.shape == expected.shape and bool(_allclose(actual, expected, atol=atol))


def equal(actual, expected) -> bool:
    """True when the arrays ``actual`` and ``expected`` have the same shape and exactly the same values."""
    return bool(_array_equal(actual, expected))


def tensors_equal(actual: torch.Tensor, expected: torch.Tensor) -> bool:
    """True when two tensors have the same shape and exactly the same values."""
    return bool(_tensors_equal(actual, expected))


def tensors_close(actual: torch.Tensor, expected: torch.Tensor, atol: float = 1e-8) -> bool:
    """True when two tensors of one shape agree within ``atol`` (and torch's default relative tolerance)."""
    return bool(_tensors_close(actual, expected, atol=atol))


def expect(actual, expected, *, what: str, mistakes: dict[str, object] | None = None,
           atol: float = 1e-8) -> None:
    """Pass when ``actual`` matches ``expected``; otherwise name the mistake.

    ``mistakes`` maps a message ("uses the online network in the target") to
    the output that mistake would produce on the same inputs. The first
    mistake whose output ``actual`` matches is reported.
    """
    if close(actual, expected, atol):
        return
    for message, wrong in (mistakes or {}).items():
        if close(actual, wrong, atol):
            raise AssertionError(f"{what}: {message}")
    raise AssertionError(f"{what}: expected {_values(expected)}, got {_values(actual)}")


def _values(value) -> str:
    return np.array2string(np.asarray(value, dtype=float), precision=4, threshold=12)


def passed(name: str, detail: str) -> None:
    """Print the one deterministic success line of a check."""
    print(f"✔ {name}: {detail}")
