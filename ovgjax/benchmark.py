"""Helpers every ``ovgjax bench ...`` command shares: timing, tables, JSON.

Timings are medians over repeated runs after a warm-up (compilation is never
timed); every result records the machine it came from.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax

from ovgjax.files import write_json  # noqa: F401  (re-exported: the benchmarks write their JSON with it)


def block(tree: Any) -> Any:
    """Wait for every array in ``tree`` (so a timing includes the work)."""
    return jax.block_until_ready(tree)


def time_call(fn: Callable[[], Any], repeats: int = 5, budget_s: float = 20.0, warmup: int = 1) -> dict[str, float]:
    """Median wall time of ``fn()`` in seconds.

    Runs ``warmup`` untimed calls, then up to ``repeats`` timed ones, stopping
    early (after at least one) once ``budget_s`` seconds have been spent.

    Returns:
      dict with ``median_s``, ``min_s``, ``runs``.
    """
    for _ in range(warmup):
        block(fn())
    times: list[float] = []
    spent = 0.0
    while len(times) < repeats and (not times or spent < budget_s):
        t0 = time.perf_counter()
        block(fn())
        dt = time.perf_counter() - t0
        times.append(dt)
        spent += dt
    return {"median_s": statistics.median(times), "min_s": min(times), "runs": len(times)}


def abstract_nbytes(fn: Callable[[], Any]) -> int:
    """Bytes of the arrays ``fn()`` returns, from their shapes and dtypes alone
    (``jax.eval_shape``: nothing is allocated or run)."""
    return sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree_util.tree_leaves(jax.eval_shape(fn)))


def device_memory_bytes() -> int:
    """Free memory of the default device: the accelerator's limit less what
    is in use where JAX reports them, else the host's available memory."""
    stats = getattr(jax.devices()[0], "memory_stats", lambda: None)()
    if stats and stats.get("bytes_limit"):
        return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    try:
        with open("/proc/meminfo") as f:
            info = dict(line.split(":", 1) for line in f)
        return int(info["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def machine_info() -> dict[str, Any]:
    """Where a benchmark ran: host, CPU count, JAX backend and devices."""
    devices = jax.devices()
    return {
        "host": platform.node(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [d.device_kind for d in devices],
    }


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub Markdown table; floats are printed with 3 significant digits."""

    def fmt(x: Any) -> str:
        if isinstance(x, float):
            return f"{x:.3g}"
        return str(x)

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(fmt(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)
