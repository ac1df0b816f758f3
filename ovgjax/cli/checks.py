"""Ranges of the commands' numeric flags, checked as argparse parses them.

Each is an argparse ``type``: a value outside its range ends the command with
exit status 2 and ``argument --flag: must be ..., got VALUE`` before anything
is built or compiled.
"""

from __future__ import annotations

import argparse
import math


def _number(kind, text: str, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (batches, steps, chunks, episodes, sizes)."""
    value = _number(int, text, "a positive integer")
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def count(text: str) -> int:
    """An integer >= 0 (how many of something, none allowed)."""
    value = _number(int, text, "an integer >= 0")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (learning rates, epochs, time budgets)."""
    value = _number(float, text, "a finite number > 0")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {value}")
    return value


def nonneg_float(text: str) -> float:
    """A finite number >= 0 (loss weights, weight decay, noise)."""
    value = _number(float, text, "a finite number >= 0")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {value}")
    return value


def fraction(text: str) -> float:
    """A number in [0, 1) (dropout)."""
    value = _number(float, text, "a number in [0, 1)")
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1), got {value}")
    return value


def at_least(low: int):
    """An integer >= ``low``."""

    def check(text: str) -> int:
        value = _number(int, text, f"an integer >= {low}")
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
        return value

    check.__name__ = f"integer >= {low}"
    return check


def float_list(text: str, check=positive_float) -> list[float]:
    """Comma-separated numbers, each passing ``check``."""
    return [check(x.strip()) for x in text.split(",") if x.strip()] or [check("")]


def int_list(text: str) -> list[int]:
    """Comma-separated positive integers (batch sizes)."""
    values = [x.strip() for x in text.split(",") if x.strip()]
    if not values:
        raise argparse.ArgumentTypeError(f"must be comma-separated positive integers, got {text!r}")
    try:
        return [positive_int(x) for x in values]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be comma-separated positive integers, got {text!r}") from None
