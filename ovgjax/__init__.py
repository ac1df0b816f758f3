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
