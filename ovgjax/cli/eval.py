"""``ovgjax eval``: OVG-Nav and its baselines on an episode set, clean and noisy."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ovgjax.checks import (
    RENDERER_HELP,
    add_graph_flags,
    claim_out,
    count,
    fail_unwritable,
    fits_rollouts,
    input_error,
    positive_int,
    renderer,
    seed_int,
)
from ovgjax.config import EPISODE, SUCCESS_RULES
from ovgjax.eval.agents import (
    AGENTS,
    NO_MODEL,
    model_folders,
    parse_variants,
)
from ovgjax.eval.evaluation import EvalConfig, evaluate, record_fits, select_episodes
from ovgjax.model.io import load_model
from ovgjax.nav.odometry import ODOMETRY_KINDS
from ovgjax.perception.detector import DETECTORS, detector_spec
from ovgjax.rollout import ProgramTooLarge
from ovgjax.scene.episodes import PRESETS, generate_split, prepare_houses, under_success_rule
from ovgjax.scene.habitat import check_in_houses, load_episodes


def _world_flags(group) -> None:
    """The rollout's budget and batching, the sensors, the detector and the success rule (``eval``'s group)."""
    group.add_argument("--max-steps", type=positive_int, default=None, help="default: the preset's (500)")
    group.add_argument("--batch", type=positive_int, default=8, help="environments per rollout")
    add_graph_flags(group)
    group.add_argument(
        "--front-candidates-only",
        action="store_true",
        help="candidates only ahead (-30/0/+30 deg), not also in open panorama directions",
    )
    group.add_argument("--small-cameras", action="store_true", help="64x48 front, 16x24 panorama views")
    group.add_argument("--renderer", type=renderer, default="jax", help=RENDERER_HELP)
    group.add_argument(
        "--detector",
        default="realistic",
        choices=sorted(DETECTORS),
        help="the goal detector: realistic (5 m range, 3 detections of one place, per-frame misses and false "
        "positives) or perfect (every goal pixel within 3 m, nothing else: the upper bound)",
    )
    group.add_argument(
        "--detector-miss", type=float, default=None, help="per-frame miss rate (default: the detector's)"
    )
    group.add_argument(
        "--detector-fp", type=float, default=None, help="per-frame false-positive rate (default: the detector's)"
    )
    group.add_argument(
        "--success",
        default=EPISODE.success_rule,
        choices=SUCCESS_RULES,
        help="success region: view-points (stop within 1 m of the goal where it is in view, as ObjectNav) or "
        "distance (anywhere navigable within 1 m of it); the episodes stay the same",
    )


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ovgjax eval",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description=__doc__.split("\n")[0].replace("``", ""),
    )
    parser.add_argument("--preset", default="tiny", choices=sorted(PRESETS), help="episode preset")
    parser.add_argument("--split", default="val", choices=("train", "val"), help="which split of the preset")
    parser.add_argument(
        "--episodes",
        default=None,
        metavar="FILE",
        help="evaluate the episodes of FILE (ovgjax generate episodes, or Habitat's ObjectNav v1 layout "
        "with scene_id .../house_NNNNNNN; .json or .json.gz) instead of the preset's --split",
    )
    parser.add_argument(
        "--trust-file",
        action="store_true",
        help="with --episodes: take the file's distances, goals and view points as they are (default: each is "
        "checked against the regenerated house and a disagreement refused); the report says so",
    )
    parser.add_argument("--agents", default="ovgnav,random", help=f"comma-separated, of {', '.join(AGENTS)}")
    parser.add_argument(
        "--model",
        default="results/train/tiny",
        help="OVGNet folder (ovgjax train --out); comma-separated folders (training seeds) are "
        "pooled, episode e run with model e mod k",
    )
    parser.add_argument("--model-commonsense-only", default=None, help="OVGNet trained with --no-visual (or several)")
    parser.add_argument("--model-visual-only", default=None, help="OVGNet trained with --no-commonsense (or several)")
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=MODELS",
        help="one more OVG-Nav agent called NAME with its own OVGNet folder(s), run on the same "
        "episodes in the same program (repeatable), e.g. a model option compared on online NRS",
    )
    parser.add_argument(
        "--settings", default="clean", help="comma-separated: clean, noisy (noise x1 + visual odometry)"
    )
    parser.add_argument(
        "--odometry",
        default="depth",
        choices=ODOMETRY_KINDS,
        help="the noisy setting's pose estimator: depth (ICP of the depth frames, on the device) or the "
        "keypoint estimators on the host, sift or orb (its reference)",
    )
    parser.add_argument(
        "--max-episodes",
        type=positive_int,
        default=None,
        help="at most this many episodes, round-robin over the houses (default: all)",
    )
    parser.add_argument(
        "--stratify",
        action="store_true",
        help="an equal number of episodes per start-to-goal distance bin (< 5 m, 5-10 m, >= 10 m): "
        "--max-episodes / 3 each, or as many as the smallest bin holds",
    )
    _world_flags(parser.add_argument_group("the rollout, sensors and detector"))
    parser.add_argument("--record", type=count, default=0, help="write a rerun recording of the first N episodes")
    parser.add_argument("--record-agents", default=None, help="comma-separated agents to record (default: all)")
    parser.add_argument("--out", default=None, help="default results/eval/<preset>")
    parser.add_argument(
        "--seed", type=seed_int, default=0, help="random seed of the rollouts (noise, detector, random subgoals)"
    )
    return parser


def _checked_args(parser: argparse.ArgumentParser, argv: list[str]):
    """(args, agents, settings, models): the flags, each agent and model found
    and read in full before anything is built or compiled; exits 2 naming
    what is wrong."""
    args = parser.parse_args(argv)
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    if not agents and not args.variant:
        parser.error(f"--agents {args.agents!r} names no agent; choose from {', '.join(AGENTS)}")
    bad = [a for a in agents if a not in AGENTS]
    if bad:
        parser.error(f"unknown agent(s) {bad}; choose from {', '.join(AGENTS)}")
    try:
        variants = parse_variants(args.variant, agents)
    except ValueError as err:
        parser.error(str(err))
    agents += list(variants)
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    if not settings or any(s not in ("clean", "noisy") for s in settings):
        parser.error(f"--settings takes clean and/or noisy, got {args.settings!r}")
    if args.record_agents is not None:
        named = [a.strip() for a in args.record_agents.split(",") if a.strip()]
        stray = [a for a in named if a not in agents]
        if not named or stray:
            parser.error(
                f"--record-agents {args.record_agents!r}: record only agents of --agents ({', '.join(agents)})"
            )
    why = record_fits(args.record, agents, args.batch)
    if why:
        parser.error(why)
    fail_unwritable(parser, "--out", args.out or f"results/eval/{args.preset}")
    models = {
        "ovgnav": args.model,
        "commonsense-only": args.model_commonsense_only,
        "visual-only": args.model_visual_only,
        **variants,
    }
    for agent in agents:  # every model is found before anything is built or compiled
        for folder in model_folders(models, agent):
            if agent in NO_MODEL:
                continue
            flag = {
                "ovgnav": "--model",
                "commonsense-only": "--model-commonsense-only",
                "visual-only": "--model-visual-only",
            }.get(agent, f"--variant {agent}=...")
            if folder is None:
                parser.error(f"agent {agent!r} needs a trained model: pass {flag} (ovgjax train --out)")
            if not (Path(folder) / "model.json").is_file():
                parser.error(
                    f"agent {agent!r}: {Path(folder) / 'model.json'} is missing (train a model with "
                    f"`ovgjax train --out {folder}` first, or pass another folder with {flag})"
                )
            try:  # read in full, so a damaged file is named before anything is built
                load_model(folder)
            except ValueError as err:
                parser.error(f"agent {agent!r}: {err}")
    try:
        args.detector_spec = detector_spec(args.detector, args.detector_miss, args.detector_fp)
    except ValueError as err:
        parser.error(f"--detector-miss / --detector-fp: {err}")
    return args, agents, settings, models


def _episodes(parser: argparse.ArgumentParser, args):
    """(preset, episodes, prepared houses, max steps) of the preset's split or
    of ``--episodes FILE``, checked against their houses."""
    preset = PRESETS[args.preset]
    max_steps = args.max_steps or preset.max_steps
    if args.episodes is None:
        episodes, houses, _ = generate_split(preset, args.split)
    else:
        try:
            episodes, house_config, doc = load_episodes(args.episodes, preset.house)
            preset = dataclasses.replace(preset, house=house_config)  # the prior oracle's training houses too
            houses = prepare_houses([e.house_seed for e in episodes], house_config)
            check_in_houses(episodes, houses, args.episodes, trust_file=args.trust_file)
        except ValueError as err:
            parser.error(str(err))
        max_steps = args.max_steps or int(doc.get("max_steps", preset.max_steps))
    try:
        episodes, houses = under_success_rule(episodes, houses, args.success)
    except ValueError as err:
        parser.error(f"--success {args.success}: {err}")
    try:
        episodes = select_episodes(episodes, args.max_episodes, args.stratify)
    except ValueError as err:
        parser.error(f"--stratify: {err}")
    return preset, episodes, houses, max_steps


def evaluate_command(argv: list[str]) -> dict:
    """``ovgjax eval``: check the flags and models, pick the episodes, and run
    ``ovgjax.eval.evaluate`` (each setting's agent programs, the report
    written after every batch)."""
    parser = _parser()
    args, agents, settings, models = _checked_args(parser, argv)
    preset, episodes, houses, max_steps = _episodes(parser, args)
    fits_rollouts(parser, max_steps, args.batch)
    out = claim_out(parser, args.out or f"results/eval/{preset.name}")
    notes = ()
    if args.episodes and args.trust_file:
        notes = (
            "The episode file's distances, goals and view points were taken as they are (--trust-file), "
            "not checked against the regenerated houses: SPL divides by the file's distances.",
        )
    config = EvalConfig(
        agents=tuple(agents),
        models=models,
        max_steps=max_steps,
        settings=tuple(settings),
        batch=args.batch,
        max_nodes=args.max_nodes,
        panorama_candidates=not args.front_candidates_only,
        small_cameras=args.small_cameras,
        renderer=args.renderer,
        detector=args.detector,
        detector_spec=args.detector_spec,
        odometry=args.odometry,
        seed=args.seed,
        decide_share=args.decide_share,
        record=args.record,
        record_agents=None if args.record_agents is None else tuple(a.strip() for a in args.record_agents.split(",")),
        success=args.success,
        title=args.episodes or f"{args.preset} {args.split}",
        notes=notes,
    )
    meta = {
        "preset": args.preset,
        "split": args.split,
        "args": {k: v for k, v in vars(args).items() if k != "detector_spec"},
    }
    try:
        return evaluate(config, episodes, houses, preset, out, meta, f"{args.episodes or args.preset}: SR by distance")
    except ProgramTooLarge as err:  # before that program ran; the report keeps the programs that finished
        raise input_error(f"ovgjax eval: --batch {args.batch}: {err}; lower --batch (or --max-nodes)") from err
