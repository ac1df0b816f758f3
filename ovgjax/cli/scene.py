"""``ovgjax generate episodes`` and ``ovgjax view house``."""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

import numpy as np

from ovgjax.benchmark import markdown_table
from ovgjax.checks import fail_unwritable, positive_int, seed_int
from ovgjax.config import EPISODE, GOAL_CATEGORIES
from ovgjax.files import write_image, write_json
from ovgjax.progress import Progress
from ovgjax.scene.arrays import rasterise
from ovgjax.scene.episodes import PRESETS, distance_bin, generate_split
from ovgjax.scene.habitat import episodes_to_json, save_episodes
from ovgjax.scene.house import HouseConfig, generate_house


def generate_episodes(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(
        prog="ovgjax generate episodes",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Generate the houses and ObjectNav episodes of a preset.",
    )
    parser.add_argument("--preset", default="tiny", choices=sorted(PRESETS), help="episode preset")
    parser.add_argument("--out", default=None, help="folder (default results/episodes/<preset>)")
    args = parser.parse_args(argv)
    preset = PRESETS[args.preset]
    out = Path(args.out or f"results/episodes/{preset.name}")
    fail_unwritable(parser, "--out", out)
    report = {"preset": preset.name, "splits": {}}
    for split in ("train", "val"):
        bar = Progress(
            preset.train_houses if split == "train" else preset.val_houses, f"{split} houses", waiting="generating"
        )
        episodes, houses, stats = generate_split(preset, split, progress=lambda d, t, m: bar.update(d, m))
        bar.close()
        doc = episodes_to_json(episodes, houses, preset, split)
        path = save_episodes(out / f"{split}.json.gz", doc)  # gzipped, as Habitat ships its episode sets
        per_cat = collections.Counter(GOAL_CATEGORIES[e.goal_category] for e in episodes)
        per_bin = collections.Counter(distance_bin(e.geodesic_distance_m) for e in episodes)
        distances = np.array([e.geodesic_distance_m for e in episodes])
        stats.update(
            episodes=len(episodes),
            per_category=dict(sorted(per_cat.items())),
            per_distance_bin={label: per_bin.get(label, 0) for _, _, label in EPISODE.distance_bins},
            geodesic_m={
                "mean": float(distances.mean()),
                **{f"p{q}": float(np.percentile(distances, q)) for q in (10, 50, 90)},
                "max": float(distances.max()),
            },
            file=str(path),
        )
        report["splits"][split] = stats
        print(f"{split}: {stats['houses']} houses, {len(episodes)} episodes -> {path}")
        print(
            f"  {stats['houses_per_s']:.2f} houses/s generated+rasterised, "
            f"{stats['houses_per_s_with_fields']:.2f} houses/s with oracle geodesic fields"
        )
    rows = [
        [c, report["splits"]["train"]["per_category"].get(c, 0), report["splits"]["val"]["per_category"].get(c, 0)]
        for c in GOAL_CATEGORIES
    ]
    print(markdown_table(["category", "train episodes", "val episodes"], rows))
    drows = [
        [
            split,
            *(s["per_distance_bin"][label] for _, _, label in EPISODE.distance_bins),
            *(f"{s['geodesic_m'][k]:.1f}" for k in ("mean", "p10", "p50", "p90", "max")),
        ]
        for split, s in report["splits"].items()
    ]
    print("\nStart-to-goal geodesic distance (episodes per bin; metres):\n")
    labels = [f"{label} episodes" for _, _, label in EPISODE.distance_bins]
    print(markdown_table(["split", *labels, "mean", "p10", "median", "p90", "max"], drows))
    write_json(out / "report.json", report)
    return report


def view_house(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(
        prog="ovgjax view house",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Top-down PNG and rerun recording of one house.",
    )
    parser.add_argument("--seed", type=seed_int, required=True, help="house seed")
    parser.add_argument("--out", default="results/view", help="output folder")
    parser.add_argument("--min-rooms", type=positive_int, default=HouseConfig.min_rooms, help="rooms at least")
    parser.add_argument("--max-rooms", type=positive_int, default=HouseConfig.max_rooms, help="rooms at most")
    parser.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out)
    if args.seed < 0:
        parser.error(f"--seed must be non-negative, got {args.seed}")
    if args.min_rooms > args.max_rooms:
        parser.error(f"--min-rooms {args.min_rooms} is more than --max-rooms {args.max_rooms}")
    from ovgjax.viz.topdown import draw_house

    house = generate_house(args.seed, HouseConfig(min_rooms=args.min_rooms, max_rooms=args.max_rooms))
    img = draw_house(house, rasterise(house))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    png = out / f"house_{args.seed}.png"
    write_image(png, img)
    print(f"wrote {png}")
    if not args.no_rrd:
        from ovgjax.viz import record

        rec = record.new_recording(f"house_{args.seed}")
        path = record.save(rec, out / f"house_{args.seed}.rrd")
        record.log_house(rec, house, img)
        rec.flush()
        print(f"wrote {path}")
