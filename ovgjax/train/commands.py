"""``ovgjax train``: OVGNet on a stored OVG data set, validated on held-out houses."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp

from ovgjax.config import LOSS, OVGNET, TRAINING
from ovgjax.dataset.snapshots import to_device
from ovgjax.dataset.storage import load_store
from ovgjax.model.ovgnet import OVGNetConfig
from ovgjax.perception.features import goal_tables
from ovgjax.perception.text import text_table
from ovgjax.train.loop import fit
from ovgjax.train.trainer import Hyper, TrainConfig, data_mesh


def train(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(prog="ovgjax train", description=__doc__.split("\n")[0].strip("`"))
    parser.add_argument("--data", default="results/ovgs/tiny", help="folder with train/ and val/ stores")
    parser.add_argument("--out", default=None, help="run folder (default results/train/<data name>)")
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--chunk", type=int, default=100, help="steps per jitted chunk (a log line each)")
    parser.add_argument("--batch", type=int, default=TRAINING.batch_size)
    parser.add_argument("--lr", type=float, default=TRAINING.learning_rate)
    parser.add_argument("--weight-decay", type=float, default=TRAINING.weight_decay)
    parser.add_argument("--alpha", type=float, default=LOSS.alpha)
    parser.add_argument("--beta", type=float, default=LOSS.beta)
    parser.add_argument("--layers", type=int, default=OVGNET.num_layers)
    parser.add_argument("--width", type=int, default=OVGNET.width)
    parser.add_argument("--no-commonsense", action="store_true", help="train without psi (Table II)")
    parser.add_argument("--no-visual", action="store_true", help="train without phi")
    parser.add_argument("--bf16", action="store_true", help="bf16 compute, f32 parameters and loss")
    parser.add_argument("--devices", default="1", help="'all' for data parallelism over local devices")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.steps % args.chunk:
        parser.error(f"--steps ({args.steps}) must be a multiple of --chunk ({args.chunk})")
    data = Path(args.data)
    try:
        train_store, manifest = load_store(data / "train")
        val_store, _ = load_store(data / "val")
    except ValueError as err:
        raise SystemExit(f"ovgjax train: {err}") from err
    table = text_table()
    if manifest["config"]["text_table_dim"] != table.dim:
        raise SystemExit(f"ovgjax train: {data} was built with {manifest['config']['text_table_dim']}-d text "
                         f"embeddings, the table has {table.dim}")
    p = train_store.feat_idx.shape[2]
    model = OVGNetConfig(visual_dim=p * table.dim, psi_dim=p, mu_dim=3 + table.dim, num_layers=args.layers,
                         width=args.width, use_commonsense=not args.no_commonsense, use_visual=not args.no_visual,
                         compute_dtype="bfloat16" if args.bf16 else "float32")
    cfg = TrainConfig(model=model, batch_size=args.batch, total_steps=args.steps)
    hyper = Hyper(jnp.float32(args.lr), jnp.float32(args.weight_decay), jnp.float32(args.alpha),
                  jnp.float32(args.beta))
    mesh = data_mesh() if args.devices == "all" and len(jax.local_devices()) > 1 else None
    out = Path(args.out or f"results/train/{data.name}")
    state, summary = fit(cfg, hyper, to_device(train_store), goal_tables(table), out, chunk_steps=args.chunk,
                         val_store=to_device(val_store), seed=args.seed, mesh=mesh)
    summary.update(train_snapshots=int(train_store.snapshots.shape[0]), val_snapshots=int(val_store.snapshots.shape[0]),
                   args=vars(args))
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    val = summary.get("val", {})
    print(f"{summary['stopped']} at step {summary['step']}: train loss {summary.get('loss', float('nan')):.4f}; "
          f"val loss {val.get('loss', float('nan')):.4f}, NRS {val.get('nrs', float('nan')):.3f}, "
          f"ESA {val.get('esa', float('nan')):.3f}, MDT {val.get('mdt_m', float('nan')):.2f} m -> {out}")
    return summary
