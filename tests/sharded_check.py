"""Run by tests/test_sharding.py in a fresh process with forced host devices.

Trains a small OVGNet on a synthetic store on 1 device and on meshes of the
first 2, 4 and 8 devices, prints JSON: per mesh, the largest parameter
difference and the shard shapes.
"""

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.snapshots import TrajectoryStore, snapshot_batch
from ovgjax.model import OVGNetConfig
from ovgjax.perception.features import MU_GEOMETRY, GoalTables
from ovgjax.train import Hyper, TrainConfig, data_mesh, init_state, make_train_chunk, shard_batch

rng = np.random.default_rng(0)
R, N, P, D, F = 6, 12, 4, 8, 40
node_time = np.where(np.arange(N)[None] < rng.integers(4, N, (R, 1)), rng.integers(0, 5, (R, N)), -1).astype(np.int32)
e = np.triu(rng.uniform(0.5, 2, (R, N, N)) * (rng.random((R, N, N)) < 0.3), 1)
store = TrajectoryStore(
    pos=rng.normal(size=(R, N, 2)).astype(np.float32),
    node_time=node_time,
    visit_time=np.where(rng.random((R, N)) < 0.4, node_time, -1).astype(np.int32),
    edges=(e + e.transpose(0, 2, 1)).astype(np.float32),
    edge_time=np.zeros((R, N, N), np.int32),
    feat_idx=rng.integers(-1, F, (R, N, P)).astype(np.int32),
    obs_time=np.ones((R, N, P), np.int32),
    hist_idx=rng.integers(0, F, (R, 3)).astype(np.int32),
    hist_slot=rng.integers(0, N * P, (R, 3)).astype(np.int32),
    hist_from=np.zeros((R, 3), np.int32),
    hist_until=np.ones((R, 3), np.int32),
    values=rng.random((R, N)).astype(np.float32),
    known=rng.random((R, N)) < 0.9,
    goal=rng.integers(0, 3, R).astype(np.int32),
    source=np.zeros(R, np.int32),
    house=np.zeros(R, np.int32),
    table=rng.normal(size=(F, D)).astype(np.float32),
    snapshots=np.array([(r, t, 0) for r in range(R) for t in range(5)], np.int32),
)
store = TrajectoryStore(*(jnp.asarray(x) for x in store))
goals = GoalTables(
    jnp.asarray(rng.normal(size=(3, D)), jnp.float32),
    jnp.zeros((3, 1, D)),
    jnp.zeros((3, 1)),
    jnp.asarray(rng.normal(size=(3, D)), jnp.float32),
)
cfg = TrainConfig(
    model=OVGNetConfig(
        visual_dim=P * D,
        psi_dim=P,
        mu_dim=MU_GEOMETRY + D,
        num_layers=2,
        width=16,
        head_width=8,
        out_hidden=8,
        placeholders=P,
    ),
    batch_size=8,
    total_steps=6,
)
hyper = Hyper.default()
state = init_state(jax.random.key(0), cfg, hyper)
single, _ = jax.jit(make_train_chunk(cfg, goals, 6))(state, hyper, store)
results = []
for n in (2, 4, 8):
    mesh = data_mesh(jax.local_devices()[:n])
    sharded, _ = jax.jit(make_train_chunk(cfg, goals, 6, mesh))(state, hyper, store)
    diff = max(
        float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
        for a, b in zip(jax.tree_util.tree_leaves(single.params), jax.tree_util.tree_leaves(sharded.params))
    )
    snap = jax.jit(lambda i, mesh=mesh: shard_batch(snapshot_batch(store, i, goals), mesh))(jnp.arange(8))
    shards = [list(s.data.shape) for s in snap.graphs.visual.addressable_shards]
    results.append({"devices": n, "max_param_diff": diff, "shards": shards})
json.dump({"local_devices": len(jax.devices()), "meshes": results}, sys.stdout)
