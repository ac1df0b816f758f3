"""``ovgjax eval``: OVG-Nav and its baselines on an episode set, clean and noisy."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.dataset.collect import field_shape, fit_boxes
from ovgjax.eval.evaluate import keep_ovg_agent, markdown_report, run_episodes, summarise
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.features import goal_tables, make_semantic_encoder
from ovgjax.perception.text import text_table
from ovgjax.progress import Progress
from ovgjax.scene.episodes import PRESETS, generate_split, interleave

AGENTS = ("ovgnav", "random", "oracle", "commonsense-only", "visual-only", "frontier")


def model_folders(models: dict[str, str | None], agent: str) -> list[str | None]:
    """The model folders of an agent (comma-separated in its flag: training
    seeds, pooled over the episodes; a folder of ``ovgjax train --seeds``,
    which holds ``seed-<s>/`` models and no model of its own, stands for its
    seeds in order); [None] for the agents without one."""
    folders = models.get(agent)
    if agent in ("random", "oracle", "frontier") or folders is None:
        return [None]
    out = []
    for f in (f.strip() for f in folders.split(",")):
        if not f:
            continue
        seeds = sorted(Path(f).glob("seed-*/model.json"), key=lambda p: _seed_of(p.parent.name))
        if seeds and not (Path(f) / "model.json").is_file():
            out += [str(p.parent) for p in seeds]
        else:
            out.append(f)
    return out


def _seed_of(name: str) -> tuple[int, str]:
    tail = name.removeprefix("seed-")
    return (int(tail), "") if tail.lstrip("-").isdigit() else (1 << 30, tail)


def parse_variants(specs: list[str], taken: list[str]) -> dict[str, str]:
    """``NAME=MODELS`` flags (more OVG-Nav agents, each with its own models)
    as {name: models}; raises ValueError naming the bad one."""
    out = {}
    for spec in specs:
        name, sep, folders = spec.partition("=")
        name = name.strip()
        if not sep or not name or not folders.strip():
            raise ValueError(f"--variant takes NAME=MODELS, got {spec!r}")
        if not all(c.isalnum() or c in "-_" for c in name):
            raise ValueError(f"--variant name {name!r}: use letters, digits, '-' and '_'")
        if name in AGENTS or name in out or name in taken:
            raise ValueError(f"--variant name {name!r} is taken (agents: {', '.join(AGENTS)})")
        out[name] = folders.strip()
    return out


def _value_fns(agent: str, models: dict[str, str | None], goals, transform) -> list:
    """One value function per model of ``agent`` (one for random and oracle)."""
    from ovgjax.model.io import load_model
    from ovgjax.nav.values import oracle_values, ovgnet_values, random_values

    if agent == "random":
        return [random_values()]
    if agent == "oracle":
        return [oracle_values(transform.origin_xy, transform.cell_size_m)]
    fns = []
    for folder in model_folders(models, agent):
        if folder is None:
            raise SystemExit(f"ovgjax eval: agent {agent!r} needs a trained model (see --help)")
        try:
            params, cfg = load_model(folder)
        except ValueError as err:
            raise SystemExit(f"ovgjax eval: {err}") from err
        fns.append(ovgnet_values(params, cfg, goals))
    return fns


class AgentInputs(NamedTuple):
    """NavInputs plus member int32[], the value function of the episode's
    agent and model in its group (one compiled program runs several value
    functions side by side)."""

    goal: jax.Array
    start: jax.Array
    field: jax.Array
    member: jax.Array


def make_agents(group: list[str], cfg, table, spec: OVGSpec, models: dict[str, str | None]):
    """``(make_policy(transform), make_inputs(episodes, starts, fields, rows))``
    of a group of agents run as one program over jobs laid out episode by
    episode: row r belongs to agent ``r % len(group)``, so every batch holds
    all the agents on the same episodes; an agent with k models (training
    seeds) runs episode e with model ``e % k``. The OVG agents differ only in
    their value function, so each environment computes every member's values
    and takes its own (OVGNet is ~3% of a GPU step); the frontier explorer is
    a different policy and runs alone."""
    from ovgjax.nav.ovgnav import make_ovgnav_policy

    encoder = make_semantic_encoder(table)
    goals = goal_tables(table)
    counts = np.array([len(model_folders(models, a)) for a in group])
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])

    def inputs(episodes, starts, fields, rows):
        rows = np.asarray(rows)
        agent, episode = rows % len(group), rows // len(group)
        member = offsets[agent] + episode % counts[agent]
        return AgentInputs(jnp.array([e.goal_category for e in episodes], jnp.int32), starts, fields,
                           jnp.asarray(member, jnp.int32))

    if "frontier" in group:
        if group != ["frontier"]:
            raise ValueError(f"the frontier explorer runs in a group of its own, not with {group}")
        from ovgjax.nav.frontier import make_frontier_policy

        return (lambda t: make_frontier_policy(cfg.camera)), inputs

    def policy(t):
        fns = [f for agent in group for f in _value_fns(agent, models, goals, t)]

        def each_members_own(ovg, inputs, key):
            return jnp.stack([f(ovg, inputs, key) for f in fns])[inputs.member]

        values = fns[0] if len(fns) == 1 else each_members_own
        return make_ovgnav_policy(cfg.camera, encoder, values, spec, pano_camera=cfg.panorama_view,
                                  label_grid=(t.origin_xy, t.cell_size_m))

    return policy, inputs


def per_agent(res: dict[str, np.ndarray], group_size: int, episodes: int) -> list[dict[str, np.ndarray]]:
    """Each agent's results on the first ``episodes`` episodes of a group's
    episode-major jobs (agent i has rows i, i + G, i + 2G, ...)."""
    return [{k: v[: episodes * group_size][i::group_size] for k, v in res.items()} for i in range(group_size)]


def agent_groups(agents: list[str]) -> list[list[str]]:
    """The programs an evaluation compiles: every OVG agent together, the
    frontier explorer alone."""
    ovg = [a for a in agents if a != "frontier"]
    return ([ovg] if ovg else []) + ([["frontier"]] if "frontier" in agents else [])


def evaluate_command(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(prog="ovgjax eval", formatter_class=argparse.ArgumentDefaultsHelpFormatter, description=__doc__.split("\n")[0].strip("`"))
    parser.add_argument("--preset", default="tiny", choices=sorted(PRESETS))
    parser.add_argument("--split", default="val", choices=("train", "val"))
    parser.add_argument("--agents", default="ovgnav,random", help=f"comma-separated, of {', '.join(AGENTS)}")
    parser.add_argument("--model", default="results/train/tiny",
                        help="OVGNet folder (ovgjax train --out); comma-separated folders (training seeds) are "
                             "pooled, episode e run with model e mod k")
    parser.add_argument("--model-commonsense-only", default=None, help="OVGNet trained with --no-visual (or several)")
    parser.add_argument("--model-visual-only", default=None, help="OVGNet trained with --no-commonsense (or several)")
    parser.add_argument("--variant", action="append", default=[], metavar="NAME=MODELS",
                        help="one more OVG-Nav agent called NAME with its own OVGNet folder(s), run on the same "
                             "episodes in the same program (repeatable), e.g. a model option compared on online NRS")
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
    try:
        variants = parse_variants(args.variant, agents)
    except ValueError as err:
        parser.error(str(err))
    agents += list(variants)
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    if any(s not in ("clean", "noisy") for s in settings):
        parser.error(f"--settings takes clean and/or noisy, got {args.settings!r}")
    models = {"ovgnav": args.model, "commonsense-only": args.model_commonsense_only,
              "visual-only": args.model_visual_only, **variants}
    for agent in agents:  # every model is found before anything is built or compiled
        for folder in model_folders(models, agent):
            if agent in ("random", "oracle", "frontier"):
                continue
            flag = {"ovgnav": "--model", "commonsense-only": "--model-commonsense-only",
                    "visual-only": "--model-visual-only"}.get(agent, f"--variant {agent}=...")
            if folder is None:
                parser.error(f"agent {agent!r} needs a trained model: pass {flag} (ovgjax train --out)")
            if not (Path(folder) / "model.json").is_file():
                parser.error(f"agent {agent!r}: {Path(folder) / 'model.json'} is missing (train a model with "
                             f"`ovgjax train --out {folder}` first, or pass another folder with {flag})")
    recorded = agents if args.record_agents is None else [a.strip() for a in args.record_agents.split(",")]
    from ovgjax.dataset.commands import sim_config

    preset = PRESETS[args.preset]
    episodes, houses, _ = generate_split(preset, args.split)
    if args.max_episodes is not None:
        episodes = interleave(episodes)[: args.max_episodes]  # spread over every house
    cfg = fit_boxes(sim_config(args.small_cameras), episodes, houses)
    table = text_table()
    spec = OVGSpec(max_nodes=args.max_nodes, feat_dim=table.dim, panorama_candidates=not args.front_candidates_only)
    max_steps = args.max_steps or preset.max_steps
    out = Path(args.out or f"results/eval/{preset.name}")
    out.mkdir(parents=True, exist_ok=True)
    summaries, timings = {}, {}
    shape = field_shape(episodes, houses)
    n = len(episodes)

    def write_report(final: bool = True) -> dict:
        # Written after every batch, so a run cut short keeps what it measured.
        report = markdown_report(summaries)
        so_far = {k: v["overall"]["episodes"] for k, v in summaries.items() if v["overall"]["episodes"] < n}
        header = (f"{args.preset} {args.split}: {len(episodes)} episodes, max {max_steps} steps, "
                  f"{cfg.camera.width}x{cfg.camera.height} camera; SR/SPL in %, ± the 95% confidence half-width\n\n")
        if so_far:
            done = "; ".join(f"{k}: the first {v} of {n} episodes" for k, v in so_far.items())
            header += (f"Incomplete (still running or cut short): {done} "
                       "(the same episodes for every agent of a program).\n\n")
        if final:
            print(header + report)
        (out / "report.md").write_text(header + report + "\n")
        doc = {"preset": args.preset, "split": args.split, "episodes": [e.episode_id for e in episodes],
               "max_steps": max_steps, "settings": settings, "agents": agents, "summaries": summaries,
               "timings": timings, "incomplete": so_far, "args": vars(args)}
        (out / "eval.json").write_text(json.dumps(doc, indent=1, default=float))
        return doc

    def keep_agents(res: dict[str, np.ndarray], names: list[str], group: list[str], done: int) -> None:
        for name, agent, own in zip(names, group, per_agent(res, len(names), done)):
            summaries[name] = summarise(own)
            folders = model_folders(models, agent)
            if len(folders) > 1:  # each training seed's own episodes, for the spread
                summaries[name]["per_model"] = [
                    {"model": f, **summarise({k: v[j :: len(folders)] for k, v in own.items()})["overall"]}
                    for j, f in enumerate(folders) if j < len(own["called_stop"])]

    for setting in settings:
        noise = 1.0 if setting == "noisy" else 0.0
        for group in agent_groups(agents):
            estimator, vo_stats = None, None
            if setting == "noisy":
                from ovgjax.nav.odometry import make_visual_odometry

                estimator, vo_stats = make_visual_odometry(cfg.camera)
            names = [a if len(settings) == 1 else f"{a} ({setting})" for a in group]
            make_policy, make_inputs = make_agents(group, cfg, table, spec, models)
            jobs = [e for e in episodes for _ in group]
            bar = Progress(len(jobs), ", ".join(names))
            t0 = time.perf_counter()
            batch = min(args.batch, len(jobs))  # no padding beyond one batch

            def each_batch(res, names=names, group=group):
                done = len(res["called_stop"]) // len(names)
                if 0 < done < n:
                    keep_agents(res, names, group, done)
                    write_report(final=False)

            res = run_episodes(jobs, houses, cfg, make_policy, make_inputs, max_steps, batch,
                               noise=noise, seed=args.seed, pose_estimator=estimator,
                               keep=None if group == ["frontier"] else keep_ovg_agent,
                               progress=lambda d, t: bar.update(d), shape=shape, each_batch=each_batch)
            bar.close()
            dt = time.perf_counter() - t0
            steps = float(np.minimum(res["stop_step"] + 1, max_steps).sum())
            timing = {"seconds": dt, "env_steps": steps, "env_steps_per_s": steps / dt, "batch": batch,
                      "program": names}
            if vo_stats is not None:
                timing["visual_odometry"] = dict(vo_stats)
                print(f"  visual odometry: {vo_stats['seconds']:.1f} s of {dt:.1f} s on the host, "
                      f"{vo_stats['frames']} frame pairs, {vo_stats['fallbacks']} fell back to the action")
            print(f"  {steps:.0f} env-steps in {dt:.1f} s ({steps / dt:.1f}/s, compile included), batch {batch}",
                  flush=True)
            keep_agents(res, names, group, n)
            for agent, name in zip(group, names):
                timings[name] = timing
                if args.record and agent != "frontier" and agent in recorded:
                    one = make_agents([agent], cfg, table, spec, models)
                    written = record(episodes[: args.record], houses, cfg, *one, max_steps, noise,
                                     args.seed, setting, out / "recordings", f"{agent}-{setting}")
                    print("  wrote " + ", ".join(str(p) for p in written))
            write_report(final=False)
    return write_report()


def record(episodes, houses, cfg, make_policy, make_inputs, max_steps: int, noise: float, seed: int, setting: str,
           folder: Path, name: str) -> list[Path]:
    """The recorded configuration of the rollout: the same episodes (and
    seed) again, alone in their batch, keeping every step's images and
    decisions (an agent's random draws may differ from its scored run's)."""
    from ovgjax.viz.episode import keep_recording, nav_trace, record_episodes

    estimator = None
    if setting == "noisy":
        from ovgjax.nav.odometry import make_visual_odometry

        estimator, _ = make_visual_odometry(cfg.camera)
    res = run_episodes(episodes, houses, cfg, make_policy, make_inputs, max_steps, len(episodes), noise=noise,
                       seed=seed, pose_estimator=estimator, keep=keep_recording, trace=nav_trace)
    return record_episodes(folder, episodes, houses, res, name)
