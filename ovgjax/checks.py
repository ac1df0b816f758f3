"""Ranges of the commands' and the benchmarks' numeric flags, checked as argparse parses them.

Each is an argparse ``type``: a value outside its range ends the command with
exit status 2 and ``argument --flag: must be ..., got VALUE`` before anything
is built or compiled.
"""

from __future__ import annotations

import argparse
import errno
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


def _ranged(kind, ok, what: str, most: int | None = None, why: str = ""):
    """An argparse type: ``kind`` (int or float, finite) whose value passes
    ``ok`` and, where given, is at most ``most`` (``why`` says what bounds it)."""

    def check(text: str):
        value = _number(kind, text, what)
        if not ok(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
        if most is not None and value > most:
            raise argparse.ArgumentTypeError(f"must be at most {most}{why}, got {value}")
        return value

    check.__name__ = what  # argparse names the type by it
    return check


# The largest count a device program holds (int32 steps, batches, indices).
INT32_MAX = 2**31 - 1
# Seeds: what ``jax.random.key`` and numpy's generators take.
SEED_LIMIT = 2**32

# Batches, steps, chunks, episodes, sizes; how many of something (none allowed);
# learning rates, epochs, time budgets; loss weights, weight decay, noise; dropout.
_INT32 = " (a count the device holds in int32)"
positive_int = _ranged(int, lambda v: v >= 1, "a positive integer", INT32_MAX, _INT32)
count = _ranged(int, lambda v: v >= 0, "an integer >= 0", INT32_MAX, _INT32)
seed_int = _ranged(int, lambda v: v >= 0, "an integer >= 0", SEED_LIMIT - 1, " (seeds are 32-bit)")
positive_float = _ranged(float, lambda v: v > 0, "a finite number > 0")
nonneg_float = _ranged(float, lambda v: v >= 0, "a finite number >= 0")
fraction = _ranged(float, lambda v: 0.0 <= v < 1.0, "a number in [0, 1)")
unit_interval = _ranged(float, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")


def at_least(low: int):
    """An integer >= ``low`` (and what int32 holds)."""
    return _ranged(int, lambda v: v >= low, f"an integer >= {low}", INT32_MAX, _INT32)


def one_house_flags(parser: argparse.ArgumentParser) -> None:
    """``--seed`` and ``--max-rooms`` of a command that draws one generated
    house (``view ovg``, ``view episode``): a validation house by default,
    kept small."""
    from ovgjax.scene.house import HouseConfig

    parser.add_argument("--seed", type=seed_int, default=1_000_000, help="house seed")
    parser.add_argument(
        "--max-rooms",
        type=at_least(HouseConfig.min_rooms),
        default=5,
        help=f"rooms of the generated house at most (it has at least {HouseConfig.min_rooms})",
    )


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
seed_list = listed(seed_int, "integers in [0, 2^32)")


def fits_int32(parser: argparse.ArgumentParser, **counts: int) -> None:
    """Exit 2 where a derived count (``name=value``: steps from epochs, steps
    times batch, ...) would overflow the device's int32."""
    for name, value in counts.items():
        if value > INT32_MAX:
            parser.error(
                f"{name.replace('_', ' ')} comes to {value}, more than int32 holds ({INT32_MAX}); ask for less"
            )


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
    a file, a folder that cannot be written, or a symbolic link on the way that
    points nowhere or to itself. Nothing is created."""
    path = Path(path)
    target = path if folder else path.parent
    for part in [*reversed(target.parents), target]:  # each folder that must be followed or made
        if part.is_symlink() and not part.exists():
            try:
                os.stat(part)
            except OSError as err:
                if err.errno == errno.ELOOP:
                    return f"{part} is a loop of symbolic links"
            return f"{part} is a symbolic link to {os.readlink(part)}, which does not exist"
    if folder and path.exists() and not path.is_dir():
        return "it exists and is not a folder"
    if not folder and path.is_dir():
        return "it is a folder, not a file"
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


DECIDE_HELP = (
    "decision slots as a share of the batch: the panorama, OVG update and values run only for the environments "
    "deciding at a step, at most this share (others wait a step, counted); 0: every environment every step"
)


def add_graph_flags(parser, decide_share: float | None = None, decide_help: str = DECIDE_HELP) -> None:
    """``--max-nodes`` (the OVG's padding) and ``--decide-share`` (decision
    slots; default ``ovgjax.config.DECIDE_SHARE``), as every command that
    runs OVG-Nav's rollout takes them."""
    from ovgjax.config import DECIDE_SHARE
    from ovgjax.ovg.graph import OVGSpec

    parser.add_argument("--max-nodes", type=positive_int, default=OVGSpec.max_nodes, help="OVG padding size (nodes)")
    share = DECIDE_SHARE if decide_share is None else decide_share
    parser.add_argument("--decide-share", type=unit_interval, default=share, help=decide_help)


def device_memory_bytes() -> int:
    """Free memory of the default device (``ovgjax.benchmark.device_memory_bytes``;
    imported here only when asked, so that a bad flag is refused before JAX starts)."""
    from ovgjax.benchmark import device_memory_bytes as free

    return free()


def fits_rollouts(parser: argparse.ArgumentParser, max_steps: int, batch: int) -> None:
    """Exit 2 where the per-step record of a batch of rollouts (actions,
    poses, decisions: about 64 bytes a step and environment) cannot fit."""
    fits_memory(parser, f"--max-steps {max_steps} at --batch {batch}", max_steps * batch * 64.0)


def fits_memory(
    parser: argparse.ArgumentParser, what: str, needed_bytes: float, lower: str = "ask for less", unit_bytes: float = 0
) -> None:
    """Exit 2 where an estimate of a program's arrays (``needed_bytes``, a
    lower bound from the flags) exceeds the device's free memory; ``lower``
    says what to ask for less of, with ``{fits}`` replaced by how many units
    of ``unit_bytes`` the free memory holds."""
    have = device_memory_bytes()
    if needed_bytes > have:
        hint = lower.format(fits=int(have // unit_bytes)) if unit_bytes else lower
        parser.error(
            f"{what} needs at least {needed_bytes / 2**30:.1f} GiB of arrays, more than the device's "
            f"{have / 2**30:.1f} GiB free; {hint}"
        )


def fits_training(parser: argparse.ArgumentParser, model, batch: int, nodes: int, members: int, stores, lower: str):
    """Exit 2, before anything compiles, where a training program of
    ``members`` vmapped runs at ``batch`` snapshots of ``nodes`` nodes
    (``ovgjax.train.train_memory``, the ``stores`` on the device beside it)
    would not fit the device's free memory; the message gives the estimate,
    the largest batch that fits and ``lower``, what else to ask for less of."""
    from ovgjax.dataset.snapshots import nbytes
    from ovgjax.train import train_memory

    est = train_memory(model, batch, nodes, members, sum(nbytes(s) for s in stores))
    have = device_memory_bytes()
    if est.total <= have:
        return est
    room = have - est.state - est.stores
    fits = int(room // (est.step / batch)) if room > 0 else 0
    gib = lambda b: f"{b / 2**30:.1f} GiB"
    parser.error(
        f"--batch {batch}{f' for {members} runs at once' if members > 1 else ''} needs about {gib(est.total)} "
        f"({gib(est.step)} for a step's arrays, {gib(est.state + est.stores)} for the parameters and stores), "
        f"more than the device's {gib(have)} free; "
        + (f"lower --batch (at most {fits} fits)" if fits else "no batch fits")
        + (f" or {lower}" if lower else "")
    )


def input_error(message: str) -> SystemExit:
    """A bad input named in one line on stderr, as exit status 2 (the status
    argparse gives a bad flag): ``raise input_error("ovgjax train: ...")``."""
    import sys

    print(message, file=sys.stderr)
    return SystemExit(2)


def claim_out(parser: argparse.ArgumentParser, path: str | Path) -> Path:
    """``path`` made this command's (``ovgjax.files.claim_folder``); exit 2
    naming the process that is writing it already."""
    from ovgjax.files import FolderBusyError, claim_folder

    try:
        return claim_folder(path, parser.prog)
    except FolderBusyError as err:
        parser.exit(2, f"{parser.prog}: --out {err}\n")
