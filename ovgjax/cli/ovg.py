"""``ovgjax view ovg``: an OVG built along an oracle path, over the house map (a PNG and a rerun recording)."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import jax.numpy as jnp
import numpy as np

from ovgjax import geometry
from ovgjax.checks import fail_unwritable, one_house_flags, positive_int
from ovgjax.config import GOAL_CATEGORIES
from ovgjax.files import write_image
from ovgjax.viz.ovg import COLOURS_BGR, build_along_oracle, draw_ovg, node_roles


def view_ovg(argv: list[str]) -> Path:
    parser = argparse.ArgumentParser(
        prog="ovgjax view ovg",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="An OVG grown along an oracle path, drawn over the house map.",
    )
    one_house_flags(parser)
    parser.add_argument("--steps", type=positive_int, default=60, help="oracle steps to grow the OVG along")
    parser.add_argument("--out", default="results/view", help="output folder")
    parser.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out)
    prep, ep, ovg, start, traj, values = build_along_oracle(args.seed, args.steps, args.max_rooms)
    img = draw_ovg(prep, ovg, start, traj, values)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    png = out / f"ovg_{args.seed}.png"
    write_image(png, img)
    print(
        f"goal {GOAL_CATEGORIES[ep.goal_category]}: {int(ovg.count)} nodes "
        f"({int(np.asarray(ovg.visited).sum())} visited), {int((np.asarray(ovg.edges) > 0).sum()) // 2} edges, "
        f"overflow {int(ovg.overflow)}; wrote {png}"
    )
    if not args.no_rrd:
        import rerun as rr

        from ovgjax.viz import record

        rec = record.new_recording(f"ovg_{args.seed}")
        path = record.save(rec, out / f"ovg_{args.seed}.rrd")
        rec.log("ovg/map", rr.Image(cv2.cvtColor(img, cv2.COLOR_BGR2RGB)), static=True)
        record.log_house(rec, prep.house)
        n = int(ovg.count)
        world = np.asarray(geometry.start_frame_to_world(ovg.pos[:n], jnp.asarray(start)))
        roles = node_roles(ovg, values)
        rgb = {k: v[::-1] for k, v in COLOURS_BGR.items()}
        rec.log(
            "ovg/nodes",
            rr.Points3D(
                np.c_[world, np.full(n, 0.3)],
                colors=[rgb[r] for r in roles],
                radii=0.12,
                labels=[f"{values[i]:.2f}" for i in range(n)],
            ),
            static=True,
        )
        e = np.asarray(ovg.edges)[:n, :n]
        strips = [[[*world[i], 0.3], [*world[j], 0.3]] for i, j in zip(*np.nonzero(np.triu(e)))]
        rec.log("ovg/edges", rr.LineStrips3D(strips, colors=[(90, 90, 90)]), static=True)
        rec.log(
            "ovg/trajectory",
            rr.LineStrips3D([np.c_[traj[:, :2], np.full(len(traj), 0.05)]], colors=[(160, 60, 120)]),
            static=True,
        )
        rec.flush()
        print(f"wrote {path}")
    return png
