"""``ovgjax bench train``: OVGNet training throughput, against PyTorch and the card.

Times the jitted training chunk (``lax.scan`` of optimisation steps with the
on-device snapshot gather, the paper's loss and Adam) on a synthetic
store of the data set's shapes (N = 128 nodes, 12 placeholders of 384-d
features, a deduplicated feature table), in float32 and bfloat16, at several
batch sizes. Reports graphs/s, the model's FLOP rate (forward + backward
counted as 3x the forward's matrix products) against the card's peak, the
time of one epoch over the paper's 343,294 training snapshots, and, where
PyTorch is installed, the same model and loss trained by PyTorch on the
same device the way the reference implementation is written (one
block-diagonal sparse adjacency per batch, ``torch.spmm``,
``torch.optim.AdamW``) as the reference ratio. ``--sweep K`` also times K
configurations trained at once under ``jax.vmap`` against one.

    ovgjax bench train [--batches 64,256] [--layers 10 --width 512]
"""

from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.bench import bench_parser, finish
from ovgjax.benchmark import machine_info, markdown_table, time_call, write_json
from ovgjax.checks import count, fail_unwritable, positive_int
from ovgjax.config import PAPER_DATASET
from ovgjax.dataset.snapshots import TrajectoryStore
from ovgjax.model.ovgnet import OVGNetConfig
from ovgjax.perception.features import MU_GEOMETRY, goal_tables
from ovgjax.perception.text import text_table
from ovgjax.train.trainer import Hyper, TrainConfig, init_state, make_train_chunk

# Dense tensor-core peaks (FLOP/s) of the cards measured here. XLA runs float32
# matrix products on GPUs in TF32 by default, so float32 is held against the
# TF32 peak.
PEAK = {"H100": {"bfloat16": 989e12, "float32": 494e12}, "H200": {"bfloat16": 989e12, "float32": 494e12}}


def synthetic_store(trajectories: int, n: int, p: int, d: int, rows: int, seed: int = 0) -> TrajectoryStore:
    """A store with the data set's shapes: random positions, ring + chord edges,
    placeholders indexing a random unit feature table, 8 snapshots a trajectory."""
    rng = np.random.default_rng(seed)
    node_time = np.tile(np.arange(n) // 4, (trajectories, 1)).astype(np.int32)
    visit_time = np.where(np.arange(n) % 4 == 0, node_time, -1).astype(np.int32)
    edges = np.zeros((trajectories, n, n), np.float32)
    i = np.arange(n - 1)
    edges[:, i, i + 1] = edges[:, i + 1, i] = 1.0
    edges[:, i[::3], np.minimum(i[::3] + 4, n - 1)] = 1.4
    edges = np.maximum(edges, np.swapaxes(edges, 1, 2))
    edge_time = np.where(edges > 0, np.maximum(node_time[:, :, None], node_time[:, None, :]), -1).astype(np.int32)
    table = rng.normal(size=(rows, d)).astype(np.float32)
    table /= np.linalg.norm(table, axis=1, keepdims=True)
    feat_idx = rng.integers(0, rows, (trajectories, n, p)).astype(np.int32)
    obs_time = np.broadcast_to(node_time[:, :, None], feat_idx.shape).astype(np.int32)
    steps = np.unique(node_time[0])[:8]
    snaps = np.array([(r, t, 4 * t) for r in range(trajectories) for t in steps], np.int32)
    # One superseded value a visited node (its view as a candidate, before the visit).
    visited = np.flatnonzero(np.arange(n) % 4 == 0)
    hist = lambda x: np.broadcast_to(np.asarray(x, np.int32), (trajectories, len(visited))).copy()
    return TrajectoryStore(
        pos=rng.uniform(-10, 10, (trajectories, n, 2)).astype(np.float32),
        node_time=node_time,
        visit_time=visit_time,
        edges=edges,
        edge_time=edge_time,
        feat_idx=feat_idx,
        obs_time=obs_time,
        hist_idx=rng.integers(0, rows, (trajectories, len(visited))).astype(np.int32),
        hist_slot=hist(visited * p),
        hist_from=hist(np.maximum(node_time[0, visited] - 1, 0)),
        hist_until=hist(node_time[0, visited]),
        values=rng.uniform(0, 1, (trajectories, n)).astype(np.float32),
        known=np.ones((trajectories, n), bool),
        goal=rng.integers(0, 21, trajectories).astype(np.int32),
        source=np.zeros(trajectories, np.int32),
        house=np.zeros(trajectories, np.int32),
        table=table,
        snapshots=snaps,
    )


def forward_flops(cfg: OVGNetConfig, n: int) -> float:
    """Matrix-product FLOPs of one forward pass on one N-node graph."""
    side = cfg.psi_dim + cfg.mu_dim
    f = 0.0
    for i in range(cfg.num_layers):
        n_in = cfg.visual_dim if i == 0 else cfg.width
        f += 2 * n * n_in * cfg.width + 2 * n * n * cfg.width + 2 * n * (cfg.width + side) * cfg.head_width
    f += 2 * n * cfg.num_layers * cfg.head_width * cfg.out_hidden + 2 * n * cfg.out_hidden
    return f


def torch_reference(cfg: OVGNetConfig, n: int, batch: int, dtype: str, steps: int, repeats: int):
    """Seconds per training step of the same model and loss in PyTorch, or None."""
    try:
        import torch
    except ImportError:
        return None
    dev = "cuda" if torch.cuda.is_available() else "cpu"
    # Match XLA's default GPU matmul precision (TF32), which PyTorch turns off by default.
    torch.backends.cuda.matmul.allow_tf32 = True
    torch.backends.cudnn.allow_tf32 = True
    g = torch.Generator(device="cpu").manual_seed(0)
    side = cfg.psi_dim + cfg.mu_dim
    layers = []
    for i in range(cfg.num_layers):
        n_in = cfg.visual_dim if i == 0 else cfg.width
        layers += [torch.nn.Linear(n_in, cfg.width), torch.nn.Linear(cfg.width + side, cfg.head_width)]
    out1, out2 = torch.nn.Linear(cfg.num_layers * cfg.head_width, cfg.out_hidden), torch.nn.Linear(cfg.out_hidden, 1)
    model = torch.nn.ModuleList(layers + [out1, out2]).to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-4)
    # The reference implementation's layout: the batch's graphs as one
    # block-diagonal sparse adjacency (sigmoid(1/d) edge weights, self-loops,
    # symmetric normalisation) and node features stacked along one axis.
    x = torch.randn(batch * n, cfg.visual_dim, generator=g).to(dev)
    s = torch.randn(batch * n, side, generator=g).to(dev)
    i = torch.arange(n - 1)
    src = torch.cat([i, i + 1, i[::3], torch.clamp(i[::3] + 4, max=n - 1)])
    dst = torch.cat([i + 1, i, torch.clamp(i[::3] + 4, max=n - 1), i[::3]])
    offs = (torch.arange(batch) * n)[:, None]
    rows = torch.cat([(src[None] + offs).reshape(-1), torch.arange(batch * n)])
    cols = torch.cat([(dst[None] + offs).reshape(-1), torch.arange(batch * n)])
    w = torch.cat(
        [torch.full(((rows.numel() - batch * n),), float(torch.sigmoid(torch.tensor(1.0)))), torch.ones(batch * n)]
    )
    deg = torch.zeros(batch * n).index_add_(0, rows, w)
    w = w / torch.sqrt(deg[rows] * deg[cols])
    adj = torch.sparse_coo_tensor(torch.stack([rows, cols]), w, (batch * n, batch * n)).coalesce().to(dev)
    e_src, e_dst = (src[None] + offs).reshape(-1).to(dev), (dst[None] + offs).reshape(-1).to(dev)
    v = torch.rand(batch * n, generator=g).to(dev)
    cast = torch.bfloat16 if dtype == "bfloat16" else None

    def step():
        with torch.autocast(dev, dtype=cast, enabled=cast is not None):
            h, heads = x, []
            for i in range(cfg.num_layers):
                # torch.spmm has no bf16 CUDA kernel: the sparse product runs in f32.
                with torch.autocast(dev, enabled=False):
                    h = torch.relu(torch.spmm(adj, layers[2 * i](h).float()))
                heads.append(torch.relu(layers[2 * i + 1](torch.cat([h, s], -1))))
            vh = torch.sigmoid(out2(torch.relu(out1(torch.cat(heads, -1))))[..., 0]).float()
        l2 = ((vh - v) ** 2).mean()
        adj_loss = (((v[e_src] - v[e_dst]) - (vh[e_src] - vh[e_dst])) ** 2).mean()
        loss = l2 + 100.0 * adj_loss
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    def run():
        for _ in range(steps):
            step()
        if dev == "cuda":
            torch.cuda.synchronize()

    run()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) / steps, torch.__version__, dev


def scale_devices(args, layers: int, width: int, p: int, d: int, n: int, per_device: int, goals, store) -> dict:
    """graphs/s on 1, 2, 4, ... devices (weak scaling), efficiency against
    linear, and the gradient all-reduce: bytes per step (ring) and its time
    measured alone, as a share of the step."""
    from jax.sharding import NamedSharding, PartitionSpec

    from ovgjax.train.trainer import data_mesh

    devices = jax.local_devices()
    counts = [k for k in (1, 2, 4, 8, 16) if k <= len(devices)]
    model = OVGNetConfig(visual_dim=p * d, psi_dim=p, mu_dim=MU_GEOMETRY + d, num_layers=layers, width=width)
    hyper = Hyper.default()
    rows, out = [], []
    base = None
    for k in counts:
        mesh = data_mesh(devices[:k])
        cfg = TrainConfig(model=model, batch_size=per_device * k, total_steps=1000)
        state = init_state(jax.random.key(0), cfg, hyper)
        chunk = jax.jit(make_train_chunk(cfg, goals, args.steps, mesh if k > 1 else None))
        t = time_call(lambda: chunk(state, hyper, store), args.repeats, args.budget_s)
        step = t["median_s"] / args.steps
        params = sum(x.size for x in jax.tree_util.tree_leaves(state.params))
        ring = 4 * params * 2 * (k - 1) / k
        reduce_s = 0.0
        if k > 1:
            grads = jax.device_put(jnp.ones((k, params), jnp.float32), NamedSharding(mesh, PartitionSpec("data")))
            total = jax.jit(lambda g: jnp.sum(g, 0), out_shardings=NamedSharding(mesh, PartitionSpec()))
            reduce_s = time_call(lambda: total(grads), args.repeats, args.budget_s)["median_s"]
        gps = cfg.batch_size / step
        base = base or gps
        row = {
            "devices": k,
            "batch": cfg.batch_size,
            "step_s": step,
            "graphs_per_s": gps,
            "efficiency": gps / (k * base),
            "epoch_s": PAPER_DATASET.num_snapshots / gps,
            "allreduce_bytes": ring,
            "allreduce_s": reduce_s,
            "allreduce_share": reduce_s / step,
        }
        out.append(row)
        rows.append(
            [
                k,
                cfg.batch_size,
                gps,
                f"{row['efficiency']:.0%}",
                row["epoch_s"] / 60,
                ring / 2**20,
                1e3 * reduce_s,
                f"{row['allreduce_share']:.0%}",
            ]
        )
    table = markdown_table(
        [
            "devices",
            "global batch",
            "graphs/s",
            "vs linear",
            "epoch min (343,294)",
            "all-reduce MiB/step",
            "all-reduce ms",
            "share of step",
        ],
        rows,
    )
    return {"rows": out, "table": table}


def _time_sweep(k, layers, width, p, d, batch, goals, store, results, steps, repeats, budget_s) -> dict:
    """K vmapped configurations (learning rates spread over a decade) against one configuration's time."""
    model = OVGNetConfig(visual_dim=p * d, psi_dim=p, mu_dim=MU_GEOMETRY + d, num_layers=layers, width=width)
    cfg = TrainConfig(model=model, batch_size=batch, total_steps=1000)
    hypers = Hyper(
        jnp.geomspace(1e-4, 1e-3, k).astype(jnp.float32),
        jnp.full(k, 1e-4),
        jnp.ones(k),
        jnp.full(k, 100.0),
        jnp.zeros(k),
    )
    states = jax.vmap(lambda key, h: init_state(key, cfg, h))(jax.random.split(jax.random.key(0), k), hypers)
    run = jax.jit(jax.vmap(make_train_chunk(cfg, goals, steps), in_axes=(0, 0, None)))
    t = time_call(lambda: run(states, hypers, store), repeats, budget_s)
    one = next(r for r in results if r["dtype"] == "float32" and r["batch"] == batch)
    sweep = {
        "configs": k,
        "batch": batch,
        "step_s": t["median_s"] / steps,
        "cost_vs_one": t["median_s"] / steps / one["step_s"],
    }
    print(
        f"sweep of {k} (batch {batch}, f32): {1e3 * sweep['step_s']:.1f} ms a step, "
        f"{sweep['cost_vs_one']:.2f}x one configuration's time",
        file=sys.stderr,
    )
    return sweep


def _table(results: list[dict]) -> str:
    """Graphs per second, model FLOP/s and the PyTorch reference, per compute type and batch."""
    rows = [
        [
            r["dtype"],
            r["batch"],
            r["graphs_per_s"],
            1e3 * r["step_s"],
            r["model_flop_per_s"] / 1e12,
            "-" if r["peak_flop_per_s"] is None else f"{r['model_flop_per_s'] / r['peak_flop_per_s']:.1%}",
            r["epoch_s"] / 60,
            "-" if "torch_step_s" not in r else 1e3 * r["torch_step_s"],
            "-" if "speedup" not in r else r["speedup"],
        ]
        for r in results
    ]
    return markdown_table(
        [
            "compute",
            "batch",
            "graphs/s",
            "ms/step",
            "model TFLOP/s",
            "of peak",
            "epoch min (343,294)",
            "PyTorch ms/step",
            "vs PyTorch",
        ],
        rows,
    )


def _parser():
    parser = bench_parser(
        "train",
        __doc__,
        "results/bench/train.json",
        batches=None,
        steps=(10, "optimisation steps per timed chunk"),
        repeats=3,
        budget_s=30.0,
    )
    parser.add_argument("--layers", type=positive_int, default=None, help="default 10 on a GPU, 2 on a CPU")
    parser.add_argument("--width", type=positive_int, default=None, help="default 512 on a GPU, 64 on a CPU")
    parser.add_argument("--nodes", type=positive_int, default=128, help="OVG nodes per graph")
    parser.add_argument("--dtypes", default="float32,bfloat16", help="comma-separated compute dtypes to time")
    parser.add_argument("--no-torch", action="store_true", help="skip the PyTorch reference")
    parser.add_argument("--sweep", type=count, default=0, help="also time K vmapped configurations (first batch, f32)")
    parser.add_argument(
        "--devices",
        default="1",
        help="'all': data-parallel scaling over 1, 2, 4, ... local devices (first batch per device)",
    )
    return parser


def _time_chunks(args, dtypes, layers: int, width: int, batches, goals, store, p: int, d: int) -> list[dict]:
    """One row a dtype and batch: a training step's time, graphs/s, model
    FLOP/s against the card's peak, and PyTorch's step beside it (the
    rows so far are written to ``args.out`` after each, marked partial)."""
    n = args.nodes
    kind = jax.devices()[0].device_kind
    peaks = next((v for k, v in PEAK.items() if k in kind), None)
    results = []
    for dtype in dtypes:
        model = OVGNetConfig(
            visual_dim=p * d, psi_dim=p, mu_dim=MU_GEOMETRY + d, num_layers=layers, width=width, compute_dtype=dtype
        )
        for b in batches:
            print(f"{dtype} batch {b}", file=sys.stderr, flush=True)
            cfg = TrainConfig(model=model, batch_size=b, total_steps=1000)
            hyper = Hyper.default()
            state = init_state(jax.random.key(0), cfg, hyper)
            chunk = jax.jit(make_train_chunk(cfg, goals, args.steps))
            t = time_call(lambda: chunk(state, hyper, store), args.repeats, args.budget_s)
            per_step = t["median_s"] / args.steps
            flops = 3 * forward_flops(model, n) * b / per_step
            row = {
                "dtype": dtype,
                "batch": b,
                "layers": layers,
                "width": width,
                "nodes": n,
                "step_s": per_step,
                "graphs_per_s": b / per_step,
                "model_flop_per_s": flops,
                "peak_flop_per_s": None if peaks is None else peaks[dtype],
                "epoch_s": PAPER_DATASET.num_snapshots / (b / per_step),
            }
            ref = None if args.no_torch else torch_reference(model, n, b, dtype, args.steps, args.repeats)
            if ref is not None:
                row.update(torch_step_s=ref[0], torch=ref[1], torch_device=ref[2], speedup=ref[0] / per_step)
            results.append(row)
            write_json(args.out, {"benchmark": "train", "partial": True, "results": results})
    return results


def main(argv: list[str] | None = None) -> dict:
    parser = _parser()
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out, folder=False)
    dtypes = [d.strip() for d in args.dtypes.split(",") if d.strip()]
    if not dtypes or any(d not in ("float32", "bfloat16") for d in dtypes):
        parser.error(f"--dtypes takes float32 and/or bfloat16, got {args.dtypes!r}")
    gpu = jax.default_backend() == "gpu"
    layers, width = args.layers or (10 if gpu else 2), args.width or (512 if gpu else 64)
    batches = args.batches or ([512, 2048] if gpu else [32, 128])
    table = text_table()
    goals = goal_tables(table)
    p, d, n = 12, table.dim, args.nodes
    store = jax.device_put(synthetic_store(64, n, p, d, rows=4096))
    results = _time_chunks(args, dtypes, layers, width, batches, goals, store, p, d)
    sweep = None
    if args.sweep > 1:
        sweep = _time_sweep(
            args.sweep, layers, width, p, d, batches[0], goals, store, results, args.steps, args.repeats, args.budget_s
        )
    scaling = scale_devices(args, layers, width, p, d, n, batches[0], goals, store) if args.devices == "all" else None
    text = _table(results)
    machine = machine_info()
    print(
        f"\nmachine: {machine['processor']}, {machine['cpu_count']} cores, jax {machine['jax']} on "
        f"{machine['backend']} ({', '.join(machine['devices'])}); OVGNet {layers} layers x {width}, {n} nodes"
    )
    print(text)
    if sweep:
        print(
            f"\nvmapped sweep: {sweep['configs']} configurations cost {sweep['cost_vs_one']:.2f}x one "
            f"({1e3 * sweep['step_s']:.1f} ms a step)"
        )
    if scaling:
        print("\ndata parallelism (batch per device fixed, f32):")
        print(scaling["table"])
    payload = {
        "benchmark": "train",
        "machine": machine,
        "results": results,
        "table": text,
        "sweep": sweep,
        "scaling": scaling,
    }
    finish(args.out, payload)
    return payload


if __name__ == "__main__":
    main()
