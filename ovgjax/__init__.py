"""ovgjax: a JAX-accelerated batch trainer and evaluator for OVG-Nav.

OVG-Nav (Yoo, Choi, Park & Oh) navigates to an object of a goal category by
planning on an Object Value Graph. ovgjax keeps every stage in fixed-shape
arrays so that whole batches of houses, graphs and rollouts run under one
``jax.jit``. Subpackages, one per stage: ``config`` (the method's numbers),
``kernels`` (FMM, Dijkstra, the FMM action rule).
"""

__version__ = "0.1.0"
