"""``ovgjax view episode``: an image strip of what the simulated agent sees."""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.checks import fail_unwritable, input_error, nonneg_float, one_house_flags, positive_int
from ovgjax.config import GOAL_CATEGORIES
from ovgjax.files import write_image
from ovgjax.nav.oracle import OracleInputs, make_oracle_policy
from ovgjax.rollout import make_rollout
from ovgjax.scene import HouseConfig, Preset, prepare_house, sample_episodes, scene_arrays
from ovgjax.sim import SimConfig, SimParams, load_scenes, make_sim
from ovgjax.viz.sensors import episode_strip


def view_episode(argv: list[str]) -> Path:
    parser = argparse.ArgumentParser(
        prog="ovgjax view episode",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Image strip of an agent following the oracle field.",
    )
    one_house_flags(parser)
    parser.add_argument("--steps", type=positive_int, default=6, help="oracle steps shown")
    parser.add_argument("--noise", type=nonneg_float, default=0.0, help="actuation and depth noise multiplier")
    parser.add_argument("--out", default="results/view", help="output folder")
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out)
    house_cfg = HouseConfig(max_rooms=args.max_rooms)
    prep = prepare_house(args.seed, house_cfg)
    preset = Preset("view", 0, 0, 0, 0, house=house_cfg)
    episodes = sample_episodes(prep, 1, preset, np.random.default_rng(args.seed), "view-")
    if not episodes:
        raise input_error(f"ovgjax view episode: house {args.seed} has no valid episode; try another --seed")
    ep = episodes[0]
    cfg = SimConfig()
    t = prep.grids.transform
    # The project's one rollout, with the oracle acting and every step's
    # observation traced.
    policy = make_oracle_policy(t.origin_xy, t.cell_size_m, cfg.camera)
    run = make_rollout(make_sim(cfg), policy, args.steps, trace=lambda obs, pstate: obs)
    scenes = load_scenes([scene_arrays(prep.house, cfg.max_boxes)], cfg)
    start = jnp.array([[*ep.start_xy, ep.start_heading_rad]], jnp.float32)
    field = jnp.asarray(prep.fields.field(ep.goal_category))[None]
    params = SimParams(jnp.full(1, args.noise), jnp.full(1, args.noise))
    out_run = run(scenes, start, params, OracleInputs(field, start), jax.random.key(args.seed))
    obs_list = [jax.tree_util.tree_map(lambda x, k=k: np.asarray(x[k, 0]), out_run.trace) for k in range(args.steps)]
    actions = [int(a) for a in np.asarray(out_run.actions[:, 0])]
    img = episode_strip(obs_list, actions, cfg)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"episode_{args.seed}.png"
    write_image(path, img)
    print(
        f"house {args.seed}, goal {GOAL_CATEGORIES[ep.goal_category]}, "
        f"{ep.geodesic_distance_m:.1f} m away; wrote {path}"
    )
    return path
