"""``ovgjax generate ovgs``: OVGs grown by a mix of policies, stored as shards."""

from __future__ import annotations

import argparse
from pathlib import Path

from ovgjax.benchmark import abstract_nbytes
from ovgjax.checks import (
    RENDERER_HELP,
    add_graph_flags,
    claim_out,
    fail_unwritable,
    fits_memory,
    input_error,
    positive_float,
    positive_int,
    renderer,
    seed_int,
)
from ovgjax.dataset.collect import POLICIES, parse_mix
from ovgjax.dataset.generate import AppendRefused, CollectConfig, StoreNotWritten, collect_store
from ovgjax.ovg.graph import init
from ovgjax.perception.text import text_table
from ovgjax.rollout import ProgramTooLarge
from ovgjax.scene.episodes import PRESETS


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ovgjax generate ovgs",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Collect OVGs with a mix of policies and store them as shards.",
    )
    parser.add_argument(
        "--preset", default="tiny", choices=sorted(PRESETS), help="episode preset whose houses are collected in"
    )
    parser.add_argument("--out", default=None, help="folder (default results/ovgs/<preset>)")
    parser.add_argument(
        "--policy",
        default="oracle",
        help="collecting policies and their shares of the episodes, e.g. oracle:0.5,ovgnav:0.5 "
        f"(of {', '.join(POLICIES)}; random = OVG-Nav with random subgoals)",
    )
    parser.add_argument("--model", default=None, help="OVGNet folder for the ovgnav policy (ovgjax train --out)")
    parser.add_argument(
        "--append",
        action="store_true",
        help="add to the store in --out (a new round, e.g. with the latest model) instead of replacing it",
    )
    parser.add_argument("--batch", type=positive_int, default=16, help="episodes per rollout batch")
    parser.add_argument(
        "--max-episodes",
        type=positive_int,
        default=None,
        help="collect at most this many episodes per split (and project the full time)",
    )
    parser.add_argument(
        "--max-val-episodes",
        type=positive_int,
        default=None,
        help="at most this many validation episodes (default: --max-episodes)",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        help="step budget of the exploring policies (default: the preset's episode limit; the "
        "oracle's covers its longest path)",
    )
    parser.add_argument(
        "--time-budget",
        type=positive_float,
        default=None,
        help="seconds of collection in all, shared by the splits in proportion to their "
        "episodes; each stops after the batch that overruns its share",
    )
    parser.add_argument("--small-cameras", action="store_true", help="64x48 front, 16x24 panorama views")
    parser.add_argument("--renderer", type=renderer, default="jax", help=RENDERER_HELP)
    add_graph_flags(
        parser,
        decide_help="decision slots of the exploring policies as a share of the batch (as in ovgjax eval; 0: every "
        "environment every step)",
    )
    parser.add_argument(
        "--front-candidates-only",
        action="store_true",
        help="candidates only ahead (-30/0/+30 deg), not also in open panorama directions",
    )
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the rollouts and the policy assignment")
    return parser


def generate_ovgs(argv: list[str]) -> dict:
    """``ovgjax generate ovgs``: check the flags and the model, then ``collect_store``."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        mix = parse_mix(args.policy)
    except ValueError as err:
        parser.error(str(err))
    value_fn = None
    table = text_table()
    if "ovgnav" in mix:
        if args.model is None:
            parser.error("--policy ovgnav needs --model (a folder written by ovgjax train)")
        from ovgjax.model.io import load_model
        from ovgjax.nav.values import ovgnet_values
        from ovgjax.perception.features import goal_tables

        try:
            params, model_cfg = load_model(args.model)
        except (ValueError, OSError) as err:
            parser.error(f"--model: {err}")
        value_fn = ovgnet_values(params, model_cfg, goal_tables(table))
    config = CollectConfig(
        preset=args.preset,
        mix=mix,
        model=args.model,
        append=args.append,
        batch=args.batch,
        max_episodes=args.max_episodes,
        max_val_episodes=args.max_val_episodes,
        max_steps=args.max_steps,
        time_budget_s=args.time_budget,
        small_cameras=args.small_cameras,
        renderer=args.renderer,
        max_nodes=args.max_nodes,
        panorama_candidates=not args.front_candidates_only,
        decide_share=args.decide_share,
        seed=args.seed,
    )
    # Each episode of a batch carries its OVG through the rollout: a lower bound, judged before anything is
    # written or compiled; each compiled collector is judged by XLA's own figure before it runs (run_batches).
    per_ovg = abstract_nbytes(lambda: init(config.ovg_spec(table.dim)))
    fits_memory(
        parser,
        f"--batch {args.batch} at --max-nodes {args.max_nodes}",
        args.batch * per_ovg,
        "lower --batch (under {fits}) or --max-nodes",
        unit_bytes=per_ovg,
    )
    out = Path(args.out or f"results/ovgs/{PRESETS[args.preset].name}")
    fail_unwritable(parser, "--out", out)
    claim_out(parser, out)
    try:
        return collect_store(config, out, value_fn)
    except AppendRefused as err:
        raise input_error(f"ovgjax generate ovgs: {err}") from err
    except StoreNotWritten as err:
        raise SystemExit(f"ovgjax generate ovgs: {err}") from err
    except ProgramTooLarge as err:
        raise input_error(f"ovgjax generate ovgs: --batch {args.batch}: {err}; lower --batch or --max-nodes") from err
