"""The benchmarks that ``ovgjax bench NAME`` runs, one module each.

Each module's ``main(argv)`` parses its flags, prints a Markdown table and
writes JSON (the machine it ran on included), and returns the JSON's
document. The flags that several benchmarks share (``--out``, ``--batches``,
``--steps``, ``--repeats``, ``--budget-s``, ``--houses``) come from one
parser (:func:`bench_parser`), and every one writes its JSON the same way
(:func:`finish`): before anything is printed, so that a closed pipe
(``| head``) cannot stop it. Run one as ``ovgjax bench NAME`` or
``python -m ovgjax.bench.NAME``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ovgjax.checks import int_list, positive_float, positive_int

BENCHES = {
    "kernels": "FMM and Dijkstra throughput against scikit-fmm and scipy",
    "sim": "simulator env-steps/s, memory, ray-box rate",
    "eval": "the OVG-Nav loop's stages: env-steps/s, compile seconds, memory",
    "loop": "the OVG-Nav loop on real episodes beside another commit's, results compared",
    "train": "OVGNet training steps/s against a PyTorch version of the same model",
    "odometry": "visual odometry's frame pairs/s, drift and fallbacks",
    "warp": "the front camera through MJX-Warp against the JAX kernel (warp extra)",
    "signal": "what the features tell about where the goal is, on unseen houses",
    "prior": "the commonsense prior against the houses' room shares",
    "world": "a preset's calibration table against MP3D and the paper",
}
"""Name -> what it measures; the module is ``ovgjax.bench.<name>``."""


def main_of(name: str) -> Any:
    """Benchmark ``name``'s ``main(argv)`` (a name of ``BENCHES``), its module
    alone imported, and only when asked: ``ovgjax --help`` and a bad choice
    import none of them."""
    if name == "eval":
        from ovgjax.bench.eval import main
    elif name == "kernels":
        from ovgjax.bench.kernels import main
    elif name == "loop":
        from ovgjax.bench.loop import main
    elif name == "odometry":
        from ovgjax.bench.odometry import main
    elif name == "prior":
        from ovgjax.bench.prior import main
    elif name == "signal":
        from ovgjax.bench.signal import main
    elif name == "sim":
        from ovgjax.bench.sim import main
    elif name == "train":
        from ovgjax.bench.train import main
    elif name == "warp":
        from ovgjax.bench.warp import main
    elif name == "world":
        from ovgjax.bench.world import main
    else:
        raise KeyError(f"no benchmark {name!r}; choose from {', '.join(sorted(BENCHES))}")
    return main


_SHARED = {
    "batches": ("--batches", int_list, "comma-separated batch sizes (none given: chosen by the backend)"),
    "steps": ("--steps", positive_int, "steps timed"),
    "repeats": ("--repeats", positive_int, "timed runs per measurement (the median is reported)"),
    "budget_s": ("--budget-s", positive_float, "stop repeating a measurement after this many seconds"),
    "houses": ("--houses", positive_int, "distinct houses in the batch"),
}


def bench_parser(
    name: str, doc: str, out: str, out_help: str = "JSON file to write", **shared: Any
) -> argparse.ArgumentParser:
    """The parser of ``ovgjax bench NAME``: ``--out`` (default ``out``) and
    the shared flags named in ``shared`` (``batches``, ``steps``, ``repeats``,
    ``budget_s``, ``houses``), each with the default given there, or with
    ``(default, help)`` for a help text of its own; a benchmark adds its own
    flags after these. ``doc``: the module docstring (its first line is the
    description)."""
    parser = argparse.ArgumentParser(
        prog=f"ovgjax bench {name}",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description=doc.strip().split("\n")[0].replace("``", ""),
    )
    parser.add_argument("--out", default=out, help=out_help)
    unknown = sorted(set(shared) - set(_SHARED))
    if unknown:
        raise ValueError(f"bench_parser: no shared flag {', '.join(unknown)}; choose from {', '.join(_SHARED)}")
    for key, (flag, kind, text) in _SHARED.items():
        if key in shared:
            default, text = shared[key] if isinstance(shared[key], tuple) else (shared[key], text)
            parser.add_argument(flag, type=kind, default=default, help=text)
    return parser


def finish(out: str | Path, doc: dict, *text: str) -> Path:
    """Write ``doc`` to the JSON file ``out``, then print ``text`` and where
    it went (JSON first: a closed pipe must not lose it)."""
    from ovgjax.benchmark import write_json  # jax: not for the command's start

    path = write_json(out, doc)
    for block in text:
        print(block)
    print(f"wrote {path}")
    return path
