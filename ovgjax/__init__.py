"""ovgjax: a JAX-accelerated batch trainer and evaluator for OVG-Nav.

OVG-Nav (Yoo, Choi, Park & Oh) navigates to an object of a goal category by
planning on an Object Value Graph. ovgjax keeps every stage in fixed-shape
arrays so that whole batches of houses, graphs and rollouts run under one
``jax.jit``. The packages, bottom to top (each imports only those before
it): ``config`` (the method's numbers), ``kernels`` (FMM, Dijkstra, the FMM
action rule), ``model`` (OVGNet), ``scene`` (procedural houses, episodes),
``sim`` (the MJX simulator), ``rollout`` (the one episode loop and its
interfaces), ``ovg`` (the graph), ``perception`` (features and values),
``nav`` (policies, value functions), ``viz`` (pictures, recordings),
``dataset`` and ``eval`` (collection and stores; scores and reports),
``train`` (the trainer) and ``cli`` (the ``ovgjax`` command).
"""

__version__ = "0.1.0"

import os as _os
import sys as _sys

# Random bits from threefry's older, non-partitionable form: XLA:CPU compiles
# the partitionable form's draws under nested vmaps (the panorama's per-view
# depth noise) about ten times slower, 15 s against 1.5 s for one program
# (docs/benchmarks.md, "Compiling"). The draws are as random either way; they
# differ bit for bit, a sharded program gathers the key where it draws, and
# the keys of ``split(key, n)`` depend on n (the rollout folds step numbers
# into its key instead, so a rollout's first steps do not depend on its length).
# Set through JAX's environment variable where JAX is not imported yet, so
# that importing ovgjax (a command's start, ``--help``) does not import JAX.
if "jax" in _sys.modules:
    _sys.modules["jax"].config.update("jax_threefry_partitionable", False)
else:
    _os.environ["JAX_THREEFRY_PARTITIONABLE"] = "false"

# XLA:CPU's code generator: its MLIR fusion emitters (XLA's default) or the
# classic ones, which compile ovgjax's programs about a third faster and run
# them about 7% slower (``ovgjax bench loop --against-xla-flags``,
# docs/benchmarks.md, "XLA:CPU's emitters": the fusion emitters set up MLIR
# pass pipelines for each of a rollout program's 1,500 kernels). The classic
# ones serve where compiling outweighs running: the test suite sets them.
# ``OVGJAX_CPU_EMITTERS`` (classic or fusion) chooses for any process that
# imports ovgjax before JAX starts its backend.
CPU_EMITTERS = {"classic": "false", "fusion": "true"}  # the values of _EMITTER_FLAG
_EMITTER_FLAG = "xla_cpu_use_fusion_emitters"
# XLA aborts the process at a flag that it does not know, so the flag is set
# only for the jaxlib versions it was measured with.
CPU_EMITTER_JAXLIB = ("0.10.",)


def use_cpu_emitters(kind: str) -> bool:
    """Set XLA:CPU's emitters (``CPU_EMITTERS``) in ``XLA_FLAGS`` for a JAX
    backend that has not started yet; an ``XLA_FLAGS`` that already names
    them wins. True where the flag is set now; False where it was there
    already or this jaxlib is not one it was measured with."""
    from importlib import metadata

    if kind not in CPU_EMITTERS:
        raise ValueError(f"XLA:CPU emitters {kind!r}: not one of {', '.join(CPU_EMITTERS)}")
    flags = _os.environ.get("XLA_FLAGS", "")
    if _EMITTER_FLAG in flags:
        return False
    try:
        version = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return False
    if not version.startswith(CPU_EMITTER_JAXLIB):
        return False
    _os.environ["XLA_FLAGS"] = f"{flags} --{_EMITTER_FLAG}={CPU_EMITTERS[kind]}".strip()
    return True


if _os.environ.get("OVGJAX_CPU_EMITTERS") in CPU_EMITTERS:  # any other value: the command refuses it
    use_cpu_emitters(_os.environ["OVGJAX_CPU_EMITTERS"])
