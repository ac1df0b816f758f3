"""``ovgjax eval``: OVG-Nav and its baselines on an episode set, clean and noisy."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.collect import fit_boxes
from ovgjax.eval.evaluate import markdown_report, run_episodes, summarise
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.features import goal_tables, make_semantic_encoder
from ovgjax.perception.text import text_table
from ovgjax.progress import Progress
from ovgjax.scene.episodes import PRESETS, generate_split

AGENTS = ("ovgnav", "random", "oracle", "commonsense-only", "visual-only", "frontier")


def _value_fn(agent: str, models: dict[str, str | None], goals, transform):
    from ovgjax.model.io import load_model
    from ovgjax.nav.values import oracle_values, ovgnet_values, random_values

    if agent == "random":
        return random_values()
    if agent == "oracle":
        return oracle_values(transform.origin_xy, transform.cell_size_m)
    folder = models[agent]
    if folder is None:
        raise SystemExit(f"ovgjax eval: agent {agent!r} needs a trained model (see --help)")
    try:
        params, cfg = load_model(folder)
    except ValueError as err:
        raise SystemExit(f"ovgjax eval: {err}") from err
    return ovgnet_values(params, cfg, goals)


def make_agent(agent: str, cfg, table, spec: OVGSpec, models: dict[str, str | None]):
    """``(make_policy(transform), make_inputs(episodes, starts, fields))`` of an agent."""
    from ovgjax.nav.ovgnav import NavInputs, make_ovgnav_policy

    encoder = make_semantic_encoder(table)
    goals = goal_tables(table)

    def inputs(episodes, starts, fields):
        return NavInputs(jnp.array([e.goal_category for e in episodes], jnp.int32), starts, fields)

    if agent == "frontier":
        from ovgjax.nav.frontier import make_frontier_policy

        return (lambda t: make_frontier_policy(cfg.camera)), inputs

    def policy(t):
        return make_ovgnav_policy(cfg.camera, encoder, _value_fn(agent, models, goals, t), spec,
                                  pano_camera=cfg.panorama_view)

    return policy, inputs


def evaluate_command(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(prog="ovgjax eval", description=__doc__.split("\n")[0].strip("`"))
    parser.add_argument("--preset", default="tiny", choices=sorted(PRESETS))
    parser.add_argument("--split", default="val", choices=("train", "val"))
    parser.add_argument("--agents", default="ovgnav,random", help=f"comma-separated, of {', '.join(AGENTS)}")
    parser.add_argument("--model", default="results/train/tiny", help="OVGNet folder (ovgjax train --out)")
    parser.add_argument("--model-commonsense-only", default=None, help="OVGNet trained with --no-visual")
    parser.add_argument("--model-visual-only", default=None, help="OVGNet trained with --no-commonsense")
    parser.add_argument("--settings", default="clean", help="comma-separated: clean, noisy (noise x1 + visual odometry)")
    parser.add_argument("--max-episodes", type=int, default=None)
    parser.add_argument("--max-steps", type=int, default=None, help="default: the preset's (500)")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--max-nodes", type=int, default=OVGSpec.max_nodes)
    parser.add_argument("--front-candidates-only", action="store_true",
                        help="candidates only ahead (-30/0/+30 deg), not also in open panorama directions")
    parser.add_argument("--small-cameras", action="store_true", help="64x48 front, 16x24 panorama views")
    parser.add_argument("--record", type=int, default=0, help="write a rerun recording of the first N episodes")
    parser.add_argument("--record-agents", default=None, help="comma-separated agents to record (default: all)")
    parser.add_argument("--out", default=None, help="default results/eval/<preset>")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    bad = [a for a in agents if a not in AGENTS]
    if bad:
        parser.error(f"unknown agent(s) {bad}; choose from {', '.join(AGENTS)}")
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    if any(s not in ("clean", "noisy") for s in settings):
        parser.error(f"--settings takes clean and/or noisy, got {args.settings!r}")
    recorded = agents if args.record_agents is None else [a.strip() for a in args.record_agents.split(",")]
    from ovgjax.dataset.commands import sim_config

    preset = PRESETS[args.preset]
    episodes, houses, _ = generate_split(preset, args.split)
    if args.max_episodes is not None:
        episodes = episodes[: args.max_episodes]
    cfg = fit_boxes(sim_config(args.small_cameras), episodes, houses)
    table = text_table()
    spec = OVGSpec(max_nodes=args.max_nodes, feat_dim=table.dim, panorama_candidates=not args.front_candidates_only)
    models = {"ovgnav": args.model, "commonsense-only": args.model_commonsense_only,
              "visual-only": args.model_visual_only}
    max_steps = args.max_steps or preset.max_steps
    out = Path(args.out or f"results/eval/{preset.name}")
    out.mkdir(parents=True, exist_ok=True)
    summaries, timings, per_episode = {}, {}, {}
    for setting in settings:
        for agent in agents:
            estimator, vo_stats = None, None
            if setting == "noisy":
                from ovgjax.nav.odometry import make_visual_odometry

                estimator, vo_stats = make_visual_odometry(cfg.camera)
            name = agent if len(settings) == 1 else f"{agent} ({setting})"
            make_policy, make_inputs = make_agent(agent, cfg, table, spec, models)
            bar = Progress(len(episodes), name)
            t0 = time.perf_counter()
            noise = 1.0 if setting == "noisy" else 0.0
            res = run_episodes(episodes, houses, cfg, make_policy, make_inputs, max_steps, args.batch,
                               noise=noise, seed=args.seed, pose_estimator=estimator,
                               progress=lambda d, t: bar.update(d))
            bar.close()
            dt = time.perf_counter() - t0
            steps = float(np.minimum(res["stop_step"] + 1, max_steps).sum())
            timings[name] = {"seconds": dt, "env_steps": steps, "env_steps_per_s": steps / dt}
            if vo_stats is not None:
                timings[name]["visual_odometry"] = dict(vo_stats)
                print(f"  visual odometry: {vo_stats['seconds']:.1f} s of {dt:.1f} s on the host, "
                      f"{vo_stats['frames']} frame pairs, {vo_stats['fallbacks']} fell back to the action")
            summaries[name] = summarise(res)
            per_episode[name] = res
            if args.record and agent != "frontier" and agent in recorded:
                written = record(episodes[: args.record], houses, cfg, make_policy, make_inputs, max_steps, noise,
                                 args.seed, setting, out / "recordings", f"{agent}-{setting}")
                print("  wrote " + ", ".join(str(p) for p in written))
    report = markdown_report(summaries)
    header = (f"{args.preset} {args.split}: {len(episodes)} episodes, max {max_steps} steps, "
              f"{cfg.camera.width}x{cfg.camera.height} camera; SR/SPL in %, ± the 95% confidence half-width\n\n")
    print(header + report)
    (out / "report.md").write_text(header + report + "\n")
    doc = {"preset": args.preset, "split": args.split, "episodes": [e.episode_id for e in episodes],
           "max_steps": max_steps, "settings": settings, "agents": agents, "summaries": summaries,
           "timings": timings, "args": vars(args)}
    (out / "eval.json").write_text(json.dumps(doc, indent=1, default=float))
    return doc


def record(episodes, houses, cfg, make_policy, make_inputs, max_steps: int, noise: float, seed: int, setting: str,
           folder: Path, name: str) -> list[Path]:
    """The recorded configuration of the rollout: the same episodes (and
    seed) again, keeping every step's images and decisions."""
    from ovgjax.viz.episode import keep_recording, nav_trace, record_episodes

    estimator = None
    if setting == "noisy":
        from ovgjax.nav.odometry import make_visual_odometry

        estimator, _ = make_visual_odometry(cfg.camera)
    res = run_episodes(episodes, houses, cfg, make_policy, make_inputs, max_steps, len(episodes), noise=noise,
                       seed=seed, pose_estimator=estimator, keep=keep_recording, trace=nav_trace)
    return record_episodes(folder, episodes, houses, res, name)
