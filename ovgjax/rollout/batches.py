"""The host side of the rollout: episodes in fixed-size batches.

Collection and evaluation both run their episodes through
:func:`run_batches`: every batch is padded to the same size (the last
episode repeated) with geodesic fields padded to one shape, so one compiled
rollout serves every batch; each batch's results come back with how many of
its rows are real. The program is compiled before its first batch runs, and
refused (:class:`ProgramTooLarge`) where XLA's figure for its arrays exceeds
the device's free memory.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.benchmark import device_memory_bytes
from ovgjax.rollout.loop import RolloutOutput
from ovgjax.scene.arrays import scene_arrays
from ovgjax.scene.episodes import Episode, PreparedHouse
from ovgjax.sim.env import SimConfig, SimParams, load_scenes, start_poses


def fit_boxes(cfg: SimConfig, episodes: list[Episode], houses: dict[int, PreparedHouse]) -> SimConfig:
    """``cfg`` with box slots for the largest house of ``episodes`` (rounded to the
    render chunk): every image column tests every slot's footprint (and a
    view that falls back tests every slot per ray), so unused ones cost as much."""
    most = max(len(houses[e.house_seed].house.boxes) for e in episodes)
    return dataclasses.replace(cfg, max_boxes=-(-most // cfg.render_chunk) * cfg.render_chunk)


def agent_steps(stop_step, waits, max_steps: int) -> np.ndarray:
    """int[B] actions each episode took: its steps up to and including its
    stop (``max_steps`` if it never stopped), less the steps it waited for a
    decision slot (``RolloutOutput.stop_step``, ``.waits``)."""
    return np.minimum(np.asarray(stop_step) + 1, max_steps) - np.asarray(waits)


def field_shape(episodes: list[Episode], houses: dict[int, PreparedHouse]) -> tuple[int, int]:
    """The geodesic-field shape that holds every house of ``episodes``: pad
    every batch to it and one compiled rollout serves them all."""
    shapes = [houses[e.house_seed].grids.navigable.shape for e in episodes]
    return max(s[0] for s in shapes), max(s[1] for s in shapes)


def batch_inputs(
    episodes: list[Episode], houses: dict[int, PreparedHouse], cfg: SimConfig, shape: tuple[int, int] | None = None
):
    """(scenes, starts float32[B, 3], fields float32[B, H, W], grid transform) of
    a batch of episodes; fields are padded with +inf to ``shape`` (default:
    the batch's own largest house)."""
    h, w = shape or field_shape(episodes, houses)
    t = houses[episodes[0].house_seed].grids.transform
    if any(houses[e.house_seed].grids.transform.origin_xy != t.origin_xy for e in episodes):
        raise ValueError("houses of one batch must share the grid origin")
    fields = np.full((len(episodes), h, w), np.inf, np.float32)
    for i, e in enumerate(episodes):
        f = houses[e.house_seed].fields.field(e.goal_category)
        if f.shape[0] > h or f.shape[1] > w:
            raise ValueError(f"house {e.house_seed}'s field {f.shape} does not fit the padded shape {(h, w)}")
        fields[i, : f.shape[0], : f.shape[1]] = f
    scenes = load_scenes([scene_arrays(houses[e.house_seed].house, cfg.max_boxes) for e in episodes], cfg)
    return scenes, jnp.asarray(start_poses(episodes)), jnp.asarray(fields), t


class ProgramTooLarge(ValueError):
    """A rollout program whose arrays would not fit the device's free memory
    (raised before it runs, so nothing is allocated for it).

    Attributes:
      batch: environments a batch; needed: XLA's figure for the compiled
      program's arguments, outputs and temporaries, in bytes; free: the
      device's free memory in bytes; fits: about how many environments a
      batch would fit (the figure grows with the batch).
    """

    def __init__(self, batch: int, needed: int, free: int):
        self.batch, self.needed, self.free = batch, needed, free
        self.fits = int(batch * free // needed)
        super().__init__(
            f"a batch of {batch} rollouts needs {size_text(needed)} of arrays (XLA's figure for the compiled "
            f"program, {needed / batch / 2**20:.1f} MiB an environment), more than the device's "
            f"{size_text(free)} free; " + (f"about {self.fits} fit a batch" if self.fits else "not one fits")
        )


def size_text(nbytes: float) -> str:
    """``nbytes`` in GiB with two decimals, or in whole MiB under a GiB."""
    return f"{nbytes / 2**30:.2f} GiB" if nbytes >= 2**30 else f"{nbytes / 2**20:.0f} MiB"


def program_bytes(compiled) -> int:
    """Bytes a compiled program holds while it runs, by XLA's buffer
    assignment: its arguments, outputs and temporaries (an output that
    reuses an argument's buffer counted once); 0 where the backend gives no figure."""
    m = compiled.memory_analysis()
    if m is None:
        return 0
    return m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes


def compiled_within_memory(run: Callable, args: tuple, batch: int) -> Callable:
    """``run`` (a ``jax.jit`` function) compiled for ``args``, once its
    arrays are known to fit the device's free memory (:class:`ProgramTooLarge`
    otherwise); a ``run`` that cannot be lowered comes back as it is."""
    if not hasattr(run, "lower"):
        return run
    compiled = run.lower(*args).compile()
    needed, free = program_bytes(compiled), device_memory_bytes()
    if needed > free:
        raise ProgramTooLarge(batch, needed, free)
    return compiled


class Batch(NamedTuple):
    """One batch run by :func:`run_batches`.

    Attributes:
      start: index of its first episode; count: its real episodes (the rest
      of the ``B`` rows repeat the last); episodes: the B episodes run;
      starts: float32[B, 3]; fields: float32[B, H, W] the goals' geodesic
      fields; out: the rollout's output.
    """

    start: int
    count: int
    episodes: list[Episode]
    starts: jax.Array
    fields: jax.Array
    out: RolloutOutput


def run_batches(
    run: Callable[..., RolloutOutput],
    episodes: list[Episode],
    houses: dict[int, PreparedHouse],
    cfg: SimConfig,
    make_inputs: Callable[[list[Episode], Any, Any, np.ndarray], Any],
    batch: int,
    shape: tuple[int, int],
    noise: float = 0.0,
    seed: int = 0,
) -> Iterator[Batch]:
    """Run ``episodes`` through ``run`` (``ovgjax.rollout.make_rollout``)
    ``batch`` at a time, yielding each :class:`Batch` as it finishes (stop
    iterating to stop early).

    Args:
      make_inputs: ``(episodes, starts, fields, rows) -> policy inputs`` of a
        batch, ``rows`` int[B] the batch's indices into ``episodes``;
      shape: the field shape of every batch (:func:`field_shape` of all
        the episodes, so that one compile serves every batch);
      noise: actuation and depth noise multiplier (0 = clean);
      seed: batch k's rollout key is ``jax.random.key(seed + k)``.

    Raises:
      ProgramTooLarge: before the first batch runs, where the compiled
        program's arrays exceed the device's free memory.
    """
    compiled = None
    for k in range(0, len(episodes), batch):
        chunk = episodes[k : k + batch]
        full = chunk + [chunk[-1]] * (batch - len(chunk))  # fixed batch shape: one compile
        rows = np.minimum(np.arange(k, k + batch), len(episodes) - 1)
        scenes, starts, fields, _ = batch_inputs(full, houses, cfg, shape)
        params = SimParams(jnp.full(batch, noise, jnp.float32), jnp.full(batch, noise, jnp.float32))  # strong f32
        args = (scenes, starts, params, make_inputs(full, starts, fields, rows), jax.random.key(seed + k))
        if compiled is None:
            compiled = compiled_within_memory(run, args, batch)
        out = compiled(*args)
        yield Batch(k, len(chunk), full, starts, fields, out)
