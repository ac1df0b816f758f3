"""``ovgjax train``: OVGNet on a stored OVG data set, validated on held-out houses."""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import jax
import jax.numpy as jnp

from ovgjax.checks import (
    at_least,
    claim_out,
    count,
    fail_unwritable,
    fits_int32,
    fits_training,
    fraction,
    input_error,
    listed,
    nonneg_float,
    positive_float,
    positive_int,
    seed_int,
    seed_list,
)
from ovgjax.config import LOSS, TRAINING
from ovgjax.dataset.storage import check_splits, load_store
from ovgjax.files import write_json
from ovgjax.model.ovgnet import POSITIONS, OVGNetConfig
from ovgjax.perception.features import goal_tables
from ovgjax.perception.text import text_table
from ovgjax.train import NothingLearned, RunConfig, run
from ovgjax.train.trainer import Hyper, TrainConfig, data_mesh, epoch_steps, model_config
from ovgjax.train.training_run import sweep as sweep_grid


def _load_data(data: Path, prog: str):
    """(train store, val store, text table) of a data folder, checked; exits
    with a message naming the bad file or the mismatch."""
    try:
        train_store, manifest = load_store(data / "train")
        val_store, val_manifest = load_store(data / "val")
        check_splits(manifest, val_manifest, data)
    except ValueError as err:
        raise input_error(f"{prog}: {err}") from err
    table = text_table()
    if manifest["config"].get("text_table_dim") != table.dim:
        raise SystemExit(
            f"{prog}: {data} was built with {manifest['config'].get('text_table_dim')}-d text "
            f"embeddings, the table has {table.dim}"
        )
    # The data's identity: every shard's checksum, in order (a resumed run must see the same data).
    digest = hashlib.sha256(
        "".join(e["sha256"] for m in (manifest, val_manifest) for e in m["shards"]).encode()
    ).hexdigest()
    return train_store, val_store, table, digest


def _variant_name(args) -> str:
    """The default run folder's suffix: each ablation gets a folder of its own."""
    named = (
        ("reference", args.reference_model),
        ("no-visual", args.no_visual),
        ("no-commonsense", args.no_commonsense),
    )
    return "-".join(x for x, on in named if on)


def _model_flags(group) -> None:
    """OVGNet's shape, its inputs and the loss's options (``train``'s argument group)."""
    group.add_argument("--layers", type=positive_int, default=OVGNetConfig.num_layers, help="GCN layers")
    group.add_argument("--width", type=positive_int, default=OVGNetConfig.width, help="GCN width")
    group.add_argument("--head-width", type=positive_int, default=OVGNetConfig.head_width, help="per-hop FCN width")
    group.add_argument("--head-depth", type=positive_int, default=OVGNetConfig.head_depth, help="per-hop FCN layers")
    group.add_argument("--out-hidden", type=positive_int, default=OVGNetConfig.out_hidden, help="output FCN width")
    group.add_argument("--out-depth", type=at_least(2), default=OVGNetConfig.out_depth, help="output FCN layers (>= 2)")
    group.add_argument("--dropout", type=fraction, default=OVGNetConfig.dropout, help="output FCN dropout in training")
    group.add_argument("--residual", action="store_true", help="residual GCN layers")
    group.add_argument(
        "--slot-width",
        type=count,
        default=OVGNetConfig.slot_width,
        help="one encoder of this width shared by the 12 placeholders, pooled over the observed ones "
        "(0: the flattened placeholders, as the paper)",
    )
    group.add_argument(
        "--positions",
        default=OVGNetConfig.positions,
        choices=POSITIONS,
        help="the node geometry the model reads: xy in the start frame (the paper's), distances from the start "
        "and from the agent's node, or both",
    )
    group.add_argument("--norm", default=OVGNetConfig.norm, choices=("none", "layer"), help="per-layer normalisation")
    group.add_argument(
        "--edge-weight",
        default=OVGNetConfig.edge_weight,
        choices=("symmetric", "sigmoid_plus_i"),
        help="GCN edge weights: symmetric normalisation, or the reference code's sigmoid(1/d) + I",
    )
    group.add_argument(
        "--reference-model",
        action="store_true",
        help="the reference code's larger OVGNet: residual, layer norm, 3-layer 512-wide per-hop "
        "FCNs, a 4-layer output FCN with dropout 0.5, sigmoid(1/d) + I, neighbour detached",
    )
    group.add_argument(
        "--stop-neighbour",
        action="store_true",
        help="no gradient through the neighbour's prediction in the adjacency loss",
    )
    group.add_argument(
        "--keep-unlabelled",
        action="store_true",
        help="also fit nodes whose value fell back to 0 (no navigable cell near them)",
    )
    group.add_argument("--no-commonsense", action="store_true", help="train without psi (Table II)")
    group.add_argument("--no-visual", action="store_true", help="train without phi")
    group.add_argument("--bf16", action="store_true", help="bf16 compute, f32 parameters and loss")


def _train_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ovgjax train",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description=__doc__.split("\n")[0].replace("``", ""),
    )
    parser.add_argument("--data", default="results/ovgs/tiny", help="folder with train/ and val/ stores")
    parser.add_argument(
        "--out",
        default=None,
        help="run folder (default results/train/<data name>, with -reference, -no-visual, -no-commonsense "
        "appended for those variants)",
    )
    parser.add_argument("--steps", type=positive_int, default=600, help="optimisation steps (ignored with --epochs)")
    parser.add_argument(
        "--epochs",
        type=positive_float,
        default=None,
        help=f"train this many passes over the training snapshots instead of --steps (the paper: "
        f"{TRAINING.epochs}); the learning rate drops x{TRAINING.lr_decay} at 1/3 and 2/3",
    )
    parser.add_argument("--chunk", type=positive_int, default=100, help="steps per jitted chunk (a log line each)")
    parser.add_argument(
        "--batch", type=positive_int, default=TRAINING.batch_size, help="snapshots per optimisation step"
    )
    parser.add_argument("--lr", type=positive_float, default=TRAINING.learning_rate, help="AdamW learning rate")
    parser.add_argument("--weight-decay", type=nonneg_float, default=TRAINING.weight_decay, help="AdamW weight decay")
    parser.add_argument("--alpha", type=nonneg_float, default=LOSS.alpha, help="weight of the L2 value loss")
    parser.add_argument("--beta", type=nonneg_float, default=LOSS.beta, help="weight of the adjacency-difference loss")
    parser.add_argument(
        "--rank-weight",
        type=nonneg_float,
        default=0.0,
        help="weight of a listwise ranking term over each snapshot's candidates beside the L2 + adjacency loss "
        "(0: the paper's loss)",
    )
    _model_flags(parser.add_argument_group("OVGNet and its loss"))
    parser.add_argument(
        "--dev-houses",
        type=count,
        default=0,
        help="hold this many training houses out of the batches and keep the model of the chunk that ranks "
        "their snapshots best (NRS); 0: keep the last",
    )
    parser.add_argument(
        "--early-stop",
        type=positive_int,
        default=None,
        help="with --dev-houses: stop after this many chunks without a better one",
    )
    parser.add_argument(
        "--devices", default="1", choices=("1", "all"), help="one device, or all local devices (data parallelism)"
    )
    parser.add_argument(
        "--seed", type=seed_int, default=0, help="initialisation and batch-order seed (one run; see --seeds)"
    )
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="delete the run folder's checkpoint, logs and published model and start over",
    )
    parser.add_argument(
        "--seeds",
        default=None,
        help="comma-separated seeds trained side by side in one compiled program (jax.vmap), "
        "each model in OUT/seed-S (pass the folder OUT to `ovgjax eval --model` to pool them)",
    )
    return parser


def _checked_train_args(parser: argparse.ArgumentParser, argv: list[str]):
    """(args, seeds or None): the flags, their combinations checked; exits 2 naming what is wrong."""
    args = parser.parse_args(argv)
    seeds = None
    if args.seeds is not None:
        try:
            seeds = seed_list(args.seeds)
        except argparse.ArgumentTypeError as err:
            parser.error(f"--seeds {err}")
        if len(set(seeds)) != len(seeds):
            parser.error(f"--seeds needs distinct integers, got {args.seeds!r}")
        if args.devices == "all":
            parser.error("--seeds and --devices all together are not supported")
    if args.epochs is None and args.steps % args.chunk:
        parser.error(f"--steps ({args.steps}) must be a multiple of --chunk ({args.chunk})")
    if args.early_stop is not None and not args.dev_houses:
        parser.error("--early-stop needs --dev-houses (the held-out houses it selects on)")
    return args, seeds


def _run_config(parser, args, seeds, train_store, val_store, select_store, table) -> RunConfig:
    """The run's model (sized for the data, the reference preset or the flags'), its memory checked
    (exits 2 when it does not fit), the training settings and hyperparameters."""
    shape = {  # the fields the reference model (--reference-model) sets itself
        "head_width": args.head_width,
        "head_depth": args.head_depth,
        "out_depth": args.out_depth,
        "dropout": args.dropout,
        "residual": args.residual,
        "norm": args.norm,
        "edge_weight": args.edge_weight,
    }
    model = model_config(
        train_store,
        table,
        args.layers,
        args.width,
        reference=args.reference_model,
        use_commonsense=not args.no_commonsense,
        use_visual=not args.no_visual,
        compute_dtype="bfloat16" if args.bf16 else "float32",
        out_hidden=args.out_hidden,
        slot_width=args.slot_width,
        positions=args.positions,
        **({} if args.reference_model else shape),
    )
    members = len(seeds) if seeds else 1
    stores = [s for s in (train_store, val_store, select_store) if s is not None]  # all on the device
    fits_training(parser, model, args.batch, train_store.pos.shape[1], members, stores, "fewer --seeds" * (members > 1))
    cfg = TrainConfig(
        model=model,
        batch_size=args.batch,
        total_steps=args.steps,
        keep_unlabelled=args.keep_unlabelled,
        stop_neighbour=args.stop_neighbour or args.reference_model,
    )
    hyper = Hyper(
        jnp.float32(args.lr),
        jnp.float32(args.weight_decay),
        jnp.float32(args.alpha),
        jnp.float32(args.beta),
        jnp.float32(args.rank_weight),
    )
    mesh = data_mesh() if args.devices == "all" and len(jax.local_devices()) > 1 else None
    config = RunConfig(
        cfg,
        hyper,
        chunk_steps=args.chunk,
        seeds=None if seeds is None else tuple(seeds),
        seed=args.seed,
        mesh=mesh,
        patience=args.early_stop,
        fresh=args.fresh,
    )
    return config


def train(argv: list[str]) -> dict:
    """``ovgjax train``: check the flags and the data, size the model, then ``ovgjax.train.run``."""
    parser = _train_parser()
    args, seeds = _checked_train_args(parser, argv)
    data = Path(args.data)
    variant = _variant_name(args)
    out = Path(args.out or f"results/train/{data.name}{'-' + variant if variant else ''}")
    fail_unwritable(parser, "--out", out)
    train_store, val_store, table, data_digest = _load_data(data, "ovgjax train")
    claim_out(parser, out)
    select_store = None
    if args.dev_houses:
        from ovgjax.dataset.snapshots import split_houses

        try:
            train_store, select_store = split_houses(train_store, args.dev_houses)
        except ValueError as err:
            parser.error(f"--dev-houses {args.dev_houses}: {data / 'train'}: {err}")
    if args.epochs is not None:
        args.steps = epoch_steps(args.epochs, int(train_store.snapshots.shape[0]), args.batch, args.chunk)
        fits_int32(parser, steps_of_the_epochs=args.steps)
    config = _run_config(parser, args, seeds, train_store, val_store, select_store, table)
    identity = {"data": data_digest, "dev_houses": args.dev_houses, "early_stop": args.early_stop}
    try:
        summary, published = run(
            config, (train_store, val_store, select_store), goal_tables(table), out, identity, vars(args)
        )
    except NothingLearned as err:
        print(f"ovgjax train: {err}. {_NAN_HINT}", file=sys.stderr)
        raise SystemExit(1) from err
    except ValueError as err:
        raise input_error(f"ovgjax train: {err}") from err
    if summary["stopped"] == "already finished":
        print(f"{out}: this run finished at step {summary['step']}; nothing changed (--fresh trains it again)")
        return summary
    for folder, part in published:
        _print_summary(part, folder)
    if summary["stopped"].startswith("non-finite"):
        print(
            f"ovgjax train: {summary['stopped']}; the model, summary and checkpoint in {out} are those of "
            f"step {summary['step']}, the last good one. {_NAN_HINT}",
            file=sys.stderr,
        )
        raise SystemExit(1)
    return summary


_NAN_HINT = "Lower the learning rate (--lr) and train again with --fresh."


def _print_summary(summary: dict, folder: Path) -> None:
    val = summary.get("val", {})
    nan = float("nan")
    if "best_step" in summary:
        sel = summary.get("select", {})
        print(
            f"kept the model of step {summary['best_step']}, the best on the held-out training houses "
            f"(NRS {sel.get('nrs', nan):.3f}; random {sel.get('random_nrs', nan):.3f}, best feature-free rule "
            f"{sel.get('best_rule_nrs', nan):.3f}); its metrics:"
        )
    print(
        f"{summary['stopped']} at step {summary['step']}: train loss {summary.get('loss', nan):.4f}; "
        f"val loss {val.get('loss', nan):.4f} (a constant: {val.get('const_loss', nan):.4f}), "
        f"NRS {val.get('nrs', nan):.3f} (random: {val.get('random_nrs', nan):.3f}, best "
        f"feature-free rule: {val.get('best_rule_nrs', nan):.3f}), "
        f"ESA {val.get('esa', nan):.3f}, MDT {val.get('mdt_m', nan):.2f} m (the reference code's definitions: "
        f"ESA {val.get('esa_ref', nan):.3f}, MDT {val.get('mdt_ref_m', nan):.2f} m) -> {folder}"
    )
    for source, part in val.get("by_source", {}).items():
        print(
            f"  {source} snapshots ({part['snapshots']}): NRS {part['nrs']:.3f} (best feature-free rule "
            f"{part['best_rule_nrs']:.3f}), ESA {part['esa']:.3f}, MDT {part['mdt_m']:.2f} m"
        )


def _sweep_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ovgjax sweep",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Train a grid of configurations at once with jax.vmap.",
    )
    parser.add_argument("--data", default="results/ovgs/tiny", help="folder with train/ and val/ stores")
    parser.add_argument("--out", default=None, help="default results/sweep/<data name>")
    parser.add_argument("--lr", default="3e-4,1e-3", help="comma-separated learning rates")
    parser.add_argument("--beta", default="10,100", help="comma-separated adjacency-loss weights")
    parser.add_argument("--seeds", type=positive_int, default=2, help="seeds per configuration")
    parser.add_argument("--steps", type=positive_int, default=300, help="optimisation steps")
    parser.add_argument("--chunk", type=positive_int, default=100, help="steps per jitted chunk (a log line each)")
    parser.add_argument("--batch", type=positive_int, default=64, help="snapshots per optimisation step")
    parser.add_argument("--layers", type=positive_int, default=2, help="GCN layers")
    parser.add_argument("--width", type=positive_int, default=64, help="GCN width")
    return parser


def sweep(argv: list[str]) -> dict:
    """``ovgjax sweep``: a grid of learning rate x beta x seed in one compiled program."""
    parser = _sweep_parser()
    args = parser.parse_args(argv)
    try:
        lrs = listed(positive_float, "finite numbers > 0")(args.lr)
        betas = listed(nonneg_float, "finite numbers >= 0")(args.beta)
    except argparse.ArgumentTypeError as err:
        parser.error(f"--lr and --beta take comma-separated numbers ({err})")
    if args.steps % args.chunk:
        parser.error(f"--steps ({args.steps}) must be a multiple of --chunk ({args.chunk})")
    data = Path(args.data)
    out = Path(args.out or f"results/sweep/{data.name}")
    fail_unwritable(parser, "--out", out)
    train_store, val_store, table, _ = _load_data(data, "ovgjax sweep")
    claim_out(parser, out)
    goals = goal_tables(table)
    cfg = TrainConfig(model_config(train_store, table, args.layers, args.width), args.batch, args.steps)
    grid = [(lr, b, s) for lr in lrs for b in betas for s in range(args.seeds)]
    fits_training(
        parser,
        cfg.model,
        args.batch,
        train_store.pos.shape[1],
        len(grid),
        [train_store, val_store],
        f"fewer configurations ({len(grid)} of --lr x --beta x --seeds)",
    )
    rows = sweep_grid(cfg, grid, train_store, val_store, goals, args.chunk)
    ranked = [r for r in rows if not r["diverged"]]
    best = max(ranked, key=lambda r: r["nrs"]) if ranked else None
    from ovgjax.benchmark import markdown_table

    cell = lambda r, k: "diverged" if r["diverged"] else r[k]
    print(
        markdown_table(
            ["lr", "beta", "seed", "val loss", "NRS", "ESA", "MDT m"],
            [[r["lr"], r["beta"], r["seed"], *(cell(r, k) for k in ("loss", "nrs", "esa", "mdt_m"))] for r in rows],
        )
    )
    out.mkdir(parents=True, exist_ok=True)
    doc = {"configs": rows, "best": best, "steps": args.steps}
    write_json(out / "sweep.json", doc)
    if best is None:
        print(f"ovgjax sweep: every configuration diverged; nothing ranked. {_NAN_HINT}", file=sys.stderr)
        raise SystemExit(1)
    dropped = len(rows) - len(ranked)
    print(
        f"best by validation NRS: lr {best['lr']}, beta {best['beta']}, seed {best['seed']} "
        f"(NRS {best['nrs']:.3f}, val loss {best['loss']:.4f}); on the same snapshots a constant prediction's "
        f"loss is {best['const_loss']:.4f} and a random choice's NRS {best['random_nrs']:.3f}"
        + (f"; {dropped} diverged configuration{'s' if dropped > 1 else ''} left out" if dropped else "")
    )
    return doc
