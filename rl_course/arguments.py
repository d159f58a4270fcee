"""Argument types for the command lines: a wrong number is refused by the parser, with its usage."""

from __future__ import annotations

import argparse


def _number(kind, text: str, smallest, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= smallest:  # also refuses NaN
        raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
    return value


def positive_int(text: str) -> int:
    return _number(int, text, 1, "at least 1")


def non_negative_int(text: str) -> int:
    return _number(int, text, 0, "0 or more")


def positive_float(text: str) -> float:
    value = _number(float, text, 0.0, "above 0")
    if value == 0:
        raise argparse.ArgumentTypeError(f"must be above 0, got {text}")
    return value
