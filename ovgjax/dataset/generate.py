"""A store of OVGs from Python: a preset's splits collected by a policy mix.

:func:`collect_store` is what ``ovgjax generate ovgs`` runs once its flags
are checked: both splits of a preset, each episode given to one policy of
the mix, collected with one compiled program a policy, the shards written
to a staging folder and published over the old store only when both splits
are whole (or appended as a new round). It returns the run's report.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
import uuid
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from ovgjax.config import DECIDE_SHARE, PAPER_DATASET
from ovgjax.dataset.collect import POLICIES, assign_policies, fitted_collector, label_stats, step_budget
from ovgjax.dataset.snapshots import concat, nbytes
from ovgjax.dataset.storage import check_append, publish_splits, save_store
from ovgjax.files import write_json
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.features import SceneEncoderSpec
from ovgjax.perception.text import text_table
from ovgjax.progress import Progress
from ovgjax.rollout import fit_boxes
from ovgjax.scene.episodes import PRESETS, generate_split, house_seeds, interleave
from ovgjax.sim.env import sim_config


class AppendRefused(ValueError):
    """The store in the folder was collected with other settings (``append``)."""


class StoreNotWritten(ValueError):
    """A split's shards could not be written (``save_store``'s refusal)."""


@dataclass(frozen=True)
class CollectConfig:
    """One collection's settings (``ovgjax generate ovgs``'s flags).

    Attributes:
      preset: the episode preset (``PRESETS``) whose houses are collected in.
      mix: policy -> share of the episodes (``POLICIES``; ``parse_mix``).
      model: the OVGNet folder of the ``ovgnav`` policy (for the record; its
        value function is ``collect_store``'s ``value_fn``).
      append: add a round to the store instead of replacing it.
      batch: episodes per rollout batch.
      max_episodes: at most this many training episodes (None: all).
      max_val_episodes: at most this many validation episodes (None:
        ``max_episodes``).
      max_steps: the exploring policies' step budget (None: the preset's;
        the oracle's covers its longest path).
      time_budget_s: seconds of collection in all, shared by the splits in
        proportion to their episodes (None: no limit).
      small_cameras: 64x48 front, 16x24 panorama views.
      renderer: the sensors' ray caster.
      max_nodes: OVG padding size.
      panorama_candidates: candidates also in open panorama directions.
      decide_share: decision slots of the exploring policies (0: ungated).
      seed: the rollouts' and the policy assignment's seed.
    """

    preset: str = "tiny"
    mix: dict[str, float] = dataclasses.field(default_factory=lambda: {"oracle": 1.0})
    model: str | None = None
    append: bool = False
    batch: int = 16
    max_episodes: int | None = None
    max_val_episodes: int | None = None
    max_steps: int | None = None
    time_budget_s: float | None = None
    small_cameras: bool = False
    renderer: str = "jax"
    max_nodes: int = OVGSpec.max_nodes
    panorama_candidates: bool = True
    decide_share: float = DECIDE_SHARE
    seed: int = 0

    def __post_init__(self):
        if self.preset not in PRESETS:
            raise ValueError(f"CollectConfig.preset {self.preset!r}; choose from {', '.join(sorted(PRESETS))}")
        bad = [p for p in self.mix if p not in POLICIES]
        if not self.mix or bad:
            raise ValueError(f"CollectConfig.mix: unknown or no policy {bad}; choose from {', '.join(POLICIES)}")

    def ovg_spec(self, feat_dim: int) -> OVGSpec:
        """The OVG shape the collectors grow."""
        return OVGSpec(max_nodes=self.max_nodes, feat_dim=feat_dim, panorama_candidates=self.panorama_candidates)


def _generate(preset) -> dict:
    """{split: (episodes interleaved house by house, houses)} of ``preset``'s training and validation splits."""
    t0 = time.perf_counter()
    splits = {}
    for split in ("train", "val"):
        bar = Progress(len(house_seeds(preset, split)), f"{split} houses", waiting="generating")
        episodes, houses, _ = generate_split(preset, split, progress=lambda d, t, m: bar.update(d))
        bar.close()
        splits[split] = (interleave(episodes), houses)
    print(f"houses and episodes in {time.perf_counter() - t0:.0f} s", flush=True)
    return splits


def _store_config(preset: str, collection: str, cfg, spec, text_dim: int, split: str) -> dict:
    """What a split's manifest records of the collection's settings (an appended round must match it)."""
    return {
        "preset": preset,
        "split": split,
        "collection": collection,
        "sim": repr(cfg),
        "ovg": dataclasses.asdict(spec),
        "text_table_dim": text_dim,
        "encoder": {"name": "scene", **dataclasses.asdict(SceneEncoderSpec())},
        "policies": list(POLICIES),
    }


def collect_store(config: CollectConfig, out: Path, value_fn=None) -> dict:
    """Collect ``config``'s store into ``out`` (``out/train``, ``out/val``,
    ``out/report.json``) and return the report; ``value_fn``: OVGNet's
    (``ovgjax.nav.values.ovgnet_values``), for the ``ovgnav`` policy.

    Raises:
      AppendRefused: ``append`` to a store of other settings (before anything compiles).
      StoreNotWritten: a split's shards were refused (nothing is published).
    """
    c, out = config, Path(out)
    table = text_table()
    spec = c.ovg_spec(table.dim)
    preset = PRESETS[c.preset]
    # A new store is collected here and replaces out/train and out/val only when both are whole;
    # one left by a run that was stopped is removed (the caller holds the folder).
    staging = out / ".staging"
    shutil.rmtree(staging, ignore_errors=True)
    splits = _generate(preset)
    # One simulator, step budget and field shape for both splits: one compile a policy.
    every = [e for eps, _ in splits.values() for e in eps]
    every_house = {s: h for _, houses in splits.values() for s, h in houses.items()}
    caps = {"train": c.max_episodes, "val": c.max_episodes if c.max_val_episodes is None else c.max_val_episodes}
    chosen = {k: eps[: caps[k]] for k, (eps, _) in splits.items()}
    cfg = fit_boxes(sim_config(c.small_cameras, c.renderer), every, every_house)
    oracle_steps = step_budget([e for eps in chosen.values() for e in eps], preset.max_steps)
    explore_steps = c.max_steps or preset.max_steps
    collection = uuid.uuid4().hex[:12]  # one id for both splits of this run (train checks it)

    store_config = partial(_store_config, preset.name, collection, cfg, spec, table.dim)
    if c.append:  # refused before anything compiles
        for split in splits:
            if (out / split / "manifest.json").is_file():
                try:
                    check_append(out / split, store_config(split))
                except ValueError as err:
                    raise AppendRefused(str(err)) from err
    collectors = {
        name: fitted_collector(
            every,
            every_house,
            table,
            cfg,
            spec,
            oracle_steps if name == "oracle" else explore_steps,
            c.batch,
            seed=c.seed,
            policy=name,
            value_fn=value_fn,
            decide_share=c.decide_share or None,
        )
        for name in c.mix
    }
    report = {
        "preset": preset.name,
        "small_cameras": c.small_cameras,
        "renderer": c.renderer,
        "batch": c.batch,
        "policy": c.mix,
        "model": c.model,
        "rollout_steps": {"oracle": oracle_steps, "explore": explore_steps},
        "time_budget_s": c.time_budget_s,
        "splits": {},
    }
    for split, (episodes, houses) in splits.items():
        share = None if c.time_budget_s is None else c.time_budget_s * len(episodes) / len(every)
        store, stats = _collect_split(c, collectors, chosen[split], houses, share, split)
        config_of_split = {
            **store_config(split),
            "rounds": [
                {
                    "policy": c.mix,
                    "model": c.model,
                    "seed": c.seed,
                    "episodes": stats["episodes"],
                    "snapshots": int(store.snapshots.shape[0]),
                    "rollout_steps": report["rollout_steps"],
                }
            ],
        }
        try:
            manifest = save_store((out if c.append else staging) / split, [store], config_of_split, append=c.append)
        except ValueError as err:
            raise StoreNotWritten(str(err)) from err
        report["splits"][split] = _split_stats(store, stats, manifest, episodes)
        print(_split_line(split, report["splits"][split]), flush=True)
        if c.append:
            write_json(out / "report.json", report)
    if not c.append:  # both splits are whole: now they replace the store that was there
        publish_splits(staging, out, list(splits))
        write_json(out / "report.json", report)
    return report


def _collect_split(c: CollectConfig, collectors, chosen, houses, share, split):
    """One split's episodes, each collected by its policy: (store, counts)."""
    owner = assign_policies(len(chosen), c.mix, c.seed)
    stores, done, counts, by_policy = [], 0, {}, {}
    t0 = time.perf_counter()
    for name in c.mix:
        mine = [e for e, o in zip(chosen, owner) if POLICIES[o] == name]
        if not mine:
            continue
        bar = Progress(len(mine), f"{split} episodes, {name}")
        t1 = time.perf_counter()
        budget = None if share is None else t1 + share * c.mix[name]
        store, n_done, got = collectors[name](mine, houses, progress=lambda d, t: bar.update(d), deadline=budget)
        bar.close()
        stores.append(store)
        done += n_done
        by_policy[name] = {
            "episodes": n_done,
            "snapshots": int(store.snapshots.shape[0]),
            "snapshots_per_episode": store.snapshots.shape[0] / max(n_done, 1),
            "seconds": time.perf_counter() - t1,
            "env_steps_per_s": got["env_steps"] / max(time.perf_counter() - t1, 1e-9),
            **got,
        }
        for key, value in got.items():
            counts[key] = counts.get(key, 0) + value
    return concat(stores), {
        "episodes": done,
        "by_policy": by_policy,
        "counts": counts,
        "seconds": time.perf_counter() - t0,
    }


def _split_stats(store, stats: dict, manifest: dict, episodes) -> dict:
    done, dt, counts = stats["episodes"], stats["seconds"], stats["counts"]
    total = len(episodes)
    n = int(store.snapshots.shape[0])
    rate = n / dt
    return {
        "episodes": done,
        "episodes_in_split": total,
        "houses": len({e.house_seed for e in episodes[:done]}),
        "snapshots": n,
        "snapshots_per_episode": n / max(done, 1),
        "store_snapshots": manifest["snapshots"],
        "by_policy": stats["by_policy"],
        "labels": label_stats(store),
        **counts,
        "bytes_on_disk": manifest["bytes_on_disk"],
        "bytes_per_snapshot": manifest["bytes_per_snapshot"],
        "bytes_per_snapshot_in_memory": nbytes(store) / max(n, 1),
        "naive_bytes_per_snapshot": manifest["naive_bytes_per_snapshot"],
        "seconds": dt,
        "snapshots_per_s": rate,
        "episodes_per_s": done / dt,
        "env_steps_per_s": counts.get("env_steps", 0) / dt,
        "projected_seconds_for_split": dt * total / max(done, 1),
        # The first batch carries the compile, so these projections are upper bounds.
        "projected_seconds_for_paper_snapshots": PAPER_DATASET.num_snapshots / max(rate, 1e-9),
    }


def _split_line(split: str, s: dict) -> str:
    """The one line a split's collection prints."""
    lab = s["labels"]
    return (
        f"{split}: {s['episodes']}/{s['episodes_in_split']} episodes ({s['houses']} houses) -> {s['snapshots']} "
        f"snapshots ({s['snapshots_per_episode']:.1f}/episode; "
        + ", ".join(f"{k} {v['snapshots']}" for k, v in s["by_policy"].items())
        + f") in {s['seconds']:.0f} s ({s['snapshots_per_s']:.1f}/s, {s['env_steps_per_s']:.0f} env-steps/s, "
        "compile included); "
        f"{s.get('dropped', 0)} snapshots dropped after a full "
        f"history log, {s.get('node_overflow', 0)} graphs full; labels: "
        f"{100 * lab['fallback_share']:.1f}% of nodes fell back to 0, |dv| over edges p50 "
        f"{lab['abs_dv_p50']:.3f} p99 {lab['abs_dv_p99']:.3f}; "
        f"{s['bytes_on_disk'] / 2**20:.2f} MiB on disk, {s['bytes_per_snapshot']:.0f} B/snapshot "
        f"vs {s['naive_bytes_per_snapshot']} B naive; projected: whole split "
        f"{s['projected_seconds_for_split'] / 60:.1f} min, {PAPER_DATASET.num_snapshots:,} snapshots "
        f"{s['projected_seconds_for_paper_snapshots'] / 60:.1f} min"
    )
