"""Ranges of the commands' numeric flags, checked as argparse parses them.

Each is an argparse ``type``: a value outside its range ends the command with
exit status 2 and ``argument --flag: must be ..., got VALUE`` before anything
is built or compiled.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path


def _number(kind, text: str, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def _ranged(kind, ok, what: str):
    """An argparse type: ``kind`` (int or float, finite) whose value passes ``ok``."""

    def check(text: str):
        value = _number(kind, text, what)
        if not ok(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
        return value

    check.__name__ = what  # argparse names the type by it
    return check


# Batches, steps, chunks, episodes, sizes; how many of something (none allowed);
# learning rates, epochs, time budgets; loss weights, weight decay, noise; dropout.
positive_int = _ranged(int, lambda v: v >= 1, "a positive integer")
count = _ranged(int, lambda v: v >= 0, "an integer >= 0")
positive_float = _ranged(float, lambda v: v > 0, "a finite number > 0")
nonneg_float = _ranged(float, lambda v: v >= 0, "a finite number >= 0")
fraction = _ranged(float, lambda v: 0.0 <= v < 1.0, "a number in [0, 1)")
unit_interval = _ranged(float, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")


def at_least(low: int):
    """An integer >= ``low``."""
    return _ranged(int, lambda v: v >= low, f"an integer >= {low}")


def listed(check, what: str):
    """An argparse type: comma-separated values, at least one, each passing ``check``."""

    def parse(text: str) -> list:
        values = [x.strip() for x in text.split(",") if x.strip()]
        try:
            if values:
                return [check(x) for x in values]
        except argparse.ArgumentTypeError:
            pass
        raise argparse.ArgumentTypeError(f"must be comma-separated {what}, got {text!r}")

    parse.__name__ = f"comma-separated {what}"
    return parse


int_list = listed(positive_int, "positive integers")  # batch sizes


def renderer(text: str) -> str:
    """The sensors' ray caster: ``jax`` or ``warp`` (only where MJX's Warp
    implementation imports: the ``warp`` extra)."""
    from ovgjax.sim.env import RENDERERS

    if text not in RENDERERS:
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(RENDERERS)}, got {text!r}")
    if text == "warp":
        from ovgjax.sim.warp_render import MISSING, available

        if not available():
            raise argparse.ArgumentTypeError(f"warp: {MISSING}")
    return text


def renderer_list(text: str) -> list[str]:
    """Comma-separated ray casters, each checked as ``renderer`` checks it."""
    values = [renderer(x.strip()) for x in text.split(",") if x.strip()]
    if not values:
        raise argparse.ArgumentTypeError(f"must be comma-separated ray casters (jax, warp), got {text!r}")
    return values


RENDERER_HELP = (
    "the sensors' ray caster: jax (ovgjax's, every backend) or warp (MJX-Warp's BVH ray caster with ovgjax's "
    "shading; NVIDIA GPUs, the warp extra)"
)


def unwritable(path: str | Path, folder: bool = True) -> str | None:
    """Why ``path`` cannot take a command's output (None: it can): a file where
    a folder goes (``folder``) or a folder where a file goes, a parent that is
    a file, or a folder that cannot be written. Nothing is created."""
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        return "it exists and is not a folder"
    if not folder and path.is_dir():
        return "it is a folder, not a file"
    target = path if folder else path.parent
    existing = target
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        return f"{existing} is a file, so {target} cannot be made"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} cannot be written"
    return None


def fail_unwritable(parser: argparse.ArgumentParser, flag: str, path: str | Path, folder: bool = True) -> None:
    """Exit 2 naming ``flag`` and ``path`` where :func:`unwritable` says why it cannot be written."""
    why = unwritable(path, folder)
    if why:
        parser.exit(2, f"{parser.prog}: {flag} {path}: {why}\n")
