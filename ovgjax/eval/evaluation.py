"""An evaluation from Python: agents on an episode set, the report written after every batch.

:func:`evaluate` is what ``ovgjax eval`` runs once its flags are checked:
each setting (clean, noisy) runs every agent program (``agent_groups``: the
OVG agents of one program share a compile) on every episode, and
``report.md``, ``eval.json`` and ``sr_by_distance.png`` are rewritten after
every batch, so a run cut short keeps what it measured.
:func:`select_episodes` picks the episodes of a budget.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ovgjax.config import DECIDE_SHARE, EPISODE
from ovgjax.eval.agents import (
    AGENTS,
    ROOM_AGENTS,
    RoomKnowledge,
    agent_groups,
    make_agents,
    model_folders,
    per_agent,
    training_prior,
)
from ovgjax.eval.report import markdown_report
from ovgjax.eval.run import keep_ovg_agent, run_episodes
from ovgjax.eval.stats import paired_comparisons, summarise
from ovgjax.files import write_atomic, write_json
from ovgjax.nav.odometry import make_odometry
from ovgjax.ovg.graph import OVGSpec
from ovgjax.perception.detector import DETECTORS, DetectorSpec
from ovgjax.perception.text import text_table
from ovgjax.progress import Progress
from ovgjax.rollout import agent_steps, field_shape, fit_boxes
from ovgjax.scene.episodes import Episode, PreparedHouse, interleave, stratify


@dataclass(frozen=True)
class EvalConfig:
    """One evaluation's settings (``ovgjax eval``'s flags).

    Attributes:
      agents: the agents, of ``ovgjax.eval.agents.AGENTS`` (and the names of
        ``models``' variants).
      models: agent -> OVGNet folder (comma-separated: training seeds pooled),
        for the agents that read a model.
      max_steps: the episode budget.
      settings: ``"clean"`` and / or ``"noisy"`` (noise x1 and ``odometry``).
      batch: environments per rollout.
      max_nodes: OVG padding size.
      panorama_candidates: candidates also in open panorama directions.
      small_cameras: 64x48 front, 16x24 panorama views.
      renderer: the sensors' ray caster (``jax`` or ``warp``).
      detector: the goal detector's name (``DETECTORS``), for the report.
      detector_spec: its settings.
      odometry: the noisy setting's pose estimator.
      seed: the rollouts' seed.
      decide_share: decision slots as a share of the batch (0: ungated).
      record: episodes recorded per agent and setting (rerun; 0: none).
      record_agents: the agents recorded (None: every agent but frontier).
      success: the success rule the episodes were picked under (for the report).
      title: the report's first words (the preset and split, or the episode file).
      notes: paragraphs the report's header adds (how the episodes were taken).
    """

    agents: tuple[str, ...]
    models: Mapping[str, str | None]
    max_steps: int
    settings: tuple[str, ...] = ("clean",)
    batch: int = 8
    max_nodes: int = OVGSpec.max_nodes
    panorama_candidates: bool = True
    small_cameras: bool = False
    renderer: str = "jax"
    detector: str = "realistic"
    detector_spec: DetectorSpec = DETECTORS["realistic"]
    odometry: str = "depth"
    seed: int = 0
    decide_share: float = DECIDE_SHARE
    record: int = 0
    record_agents: tuple[str, ...] | None = None
    success: str = EPISODE.success_rule
    title: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        names = set(AGENTS) | set(self.models)
        bad = [a for a in self.agents if a not in names]
        if not self.agents or bad:
            raise ValueError(f"EvalConfig.agents: unknown or none {bad or list(self.agents)}; choose from {AGENTS}")
        if not self.settings or any(s not in ("clean", "noisy") for s in self.settings):
            raise ValueError(f"EvalConfig.settings takes clean and/or noisy, got {self.settings!r}")
        why = record_fits(self.record, self.agents, self.batch)
        if why:
            raise ValueError(f"EvalConfig: {why}")


def record_fits(record: int, agents, batch: int) -> str | None:
    """Why ``record`` episodes cannot be recorded (None if they can): a
    recording is kept from the scored run's first batch, whose rows hold the
    OVG agents episode by episode (``make_agents``)."""
    group = next(iter(agent_groups(list(agents))), [])
    if not record or group == ["frontier"] or record * len(group) <= batch:
        return None
    return (
        f"--record {record}: recordings are kept from the scored run's first batch, which holds "
        f"{batch // len(group)} episodes of the {len(group)} agents at --batch {batch}; record at most "
        f"{batch // len(group)} or raise --batch to {record * len(group)}"
    )


def select_episodes(
    episodes: list[Episode], max_episodes: int | None = None, stratified: bool = False
) -> list[Episode]:
    """The episodes evaluated: ``max_episodes`` of them round-robin over the
    houses, or (``stratified``) an equal number per start-to-goal distance
    bin. Raises ValueError when a bin cannot be filled."""
    if stratified:
        return stratify(episodes, max_episodes)
    if max_episodes is not None:
        return interleave(episodes)[:max_episodes]  # spread over every house
    return episodes


def incomplete(expected: list[str], summaries: dict, n: int) -> dict[str, int]:
    """{agent: episodes done} of every expected agent that has not finished
    all ``n`` episodes, those whose program has not started among them (0)."""
    done = {k: v["overall"]["episodes"] for k, v in summaries.items()}
    return {k: done.get(k, 0) for k in expected if done.get(k, 0) < n}


def sr_by_distance_png(path: Path, summaries: dict, title: str) -> Path:
    """A PNG of each agent's SR by start-to-goal distance bin, with its 95% half-width."""
    from ovgjax.viz.charts import grouped_bars

    bins = [label for _, _, label in EPISODE.distance_bins]
    names = list(summaries)
    sr = np.full((len(names), len(bins)), np.nan)
    ci = np.full_like(sr, np.nan)
    for i, name in enumerate(names):
        for j, b in enumerate(bins):
            cell = summaries[name].get("per_distance", {}).get(b)
            if cell and cell["episodes"]:
                sr[i, j], ci[i, j] = 100 * cell["sr"][0], 100 * cell["sr"][1]
    labels = [f"{b} ({summaries[names[0]].get('per_distance', {}).get(b, {}).get('episodes', 0)})" for b in bins]
    return grouped_bars(path, title, labels, names, sr, ci)


def _detector_text(d: DetectorSpec) -> str:
    return (
        f"range {d.max_range_m:g} m, {d.confirmations} detection{'s' if d.confirmations > 1 else ''} of a place, "
        f"miss {d.miss_rate:g}, false positive {d.false_positive_rate:g} per frame"
    )


class _Report:
    """The evaluation's files, rewritten as results arrive."""

    def __init__(self, config: EvalConfig, episodes, camera, out: Path, meta: dict, chart_title: str):
        self.config, self.episodes, self.camera, self.out = config, episodes, camera, out
        self.meta, self.chart_title = meta, chart_title
        self.summaries: dict[str, Any] = {}
        self.timings: dict[str, Any] = {}
        c = config
        # Every program's agents by the name they report under: one not yet run is incomplete too.
        self.expected = [
            name for st in c.settings for g in agent_groups(list(c.agents)) for name in _names(g, st, c.settings)
        ]

    def write(self, final: bool = True) -> dict:
        c, n = self.config, len(self.episodes)
        pairs = paired_comparisons(self.summaries)  # once for the report and the JSON (bootstraps are not free)
        report = markdown_report(self.summaries, tuple(c.settings), pairs)
        so_far = incomplete(self.expected, self.summaries, n)
        header = (
            f"{c.title}: {n} episodes, max {c.max_steps} steps, "
            f"{self.camera.width}x{self.camera.height} camera, success at {c.success}, {c.detector} detector "
            f"({_detector_text(c.detector_spec)}); "
            "SR/SPL in %, ± the 95% confidence half-width\n\n"
        )
        header += "".join(f"{note}\n\n" for note in c.notes)
        if so_far:
            done = "; ".join(f"{k}: the first {v} of {n} episodes" for k, v in so_far.items())
            header += (
                f"Incomplete (still running or cut short): {done} (the same episodes for every agent of a program).\n\n"
            )
        if final:
            print(header + report)
        write_atomic(self.out / "report.md", header + report + "\n")
        if self.summaries:
            sr_by_distance_png(self.out / "sr_by_distance.png", self.summaries, self.chart_title)
        doc = {
            "preset": self.meta.get("preset"),
            "split": self.meta.get("split"),
            "episodes": [e.episode_id for e in self.episodes],
            "max_steps": c.max_steps,
            "settings": list(c.settings),
            "agents": list(c.agents),
            "summaries": self.summaries,
            "paired": pairs,
            "timings": self.timings,
            "incomplete": so_far,
            "detector": dataclasses.asdict(c.detector_spec),
            "success_rule": c.success,
            "args": self.meta.get("args", {}),
        }
        write_json(self.out / "eval.json", doc)
        return doc

    def keep(self, res: dict[str, np.ndarray], names: list[str], group: list[str], done: int) -> None:
        for name, agent, own in zip(names, group, per_agent(res, len(names), done)):
            self.summaries[name] = summarise(own)
            folders = model_folders(self.config.models, agent)
            if len(folders) > 1:  # each training seed's own episodes, for the spread
                self.summaries[name]["per_model"] = [
                    {"model": f, **summarise({k: v[j :: len(folders)] for k, v in own.items()})["overall"]}
                    for j, f in enumerate(folders)
                    if j < len(own["called_stop"])
                ]


def _names(group: list[str], setting: str, settings) -> list[str]:
    return [a if len(settings) == 1 else f"{a} ({setting})" for a in group]


def evaluate(
    config: EvalConfig,
    episodes: list[Episode],
    houses: dict[int, PreparedHouse],
    preset,
    out: Path,
    meta: dict | None = None,
    chart_title: str | None = None,
) -> dict:
    """Run ``config``'s agents on ``episodes`` (of ``houses``; ``preset``: the
    houses' preset, whose training houses give the prior-oracle its prior)
    and write ``out``'s report.md, eval.json and sr_by_distance.png; returns
    eval.json's document. ``meta``: its preset, split and args entries;
    ``chart_title``: the PNG's title (default: ``config.title``)."""
    from ovgjax.sim.env import sim_config

    c = config
    cfg = fit_boxes(sim_config(c.small_cameras, c.renderer), episodes, houses)
    table = text_table()
    spec = OVGSpec(max_nodes=c.max_nodes, feat_dim=table.dim, panorama_candidates=c.panorama_candidates)
    report = _Report(c, episodes, cfg.camera, Path(out), meta or {}, chart_title or c.title)
    shape = field_shape(episodes, houses)
    n = len(episodes)
    # The room-level bounds know each house's rooms and the training houses' prior, never the field.
    rooms = RoomKnowledge(houses, training_prior(preset)) if set(c.agents) & set(ROOM_AGENTS) else None
    recorded = list(c.agents) if c.record_agents is None else list(c.record_agents)
    parts = (cfg, table, spec, rooms)
    for setting in c.settings:
        for group in agent_groups(list(c.agents)):
            names = _names(group, setting, c.settings)

            def each_batch(res, names=names, group=group):
                done = len(res["called_stop"]) // len(names)
                if 0 < done < n:
                    report.keep(res, names, group, done)
                    report.write(final=False)

            rows = _recorded_rows(c, group, recorded, n)
            res, timing, kept = run_program(c, group, names, setting, episodes, houses, parts, shape, each_batch, rows)
            report.keep(res, names, group, n)
            for name in names:
                report.timings[name] = timing
            for g, agent in enumerate(group):
                mine = [j for j, (_, a) in enumerate(rows) if a == g]
                if mine:
                    from ovgjax.viz.episode import record_episodes

                    one = {k: v[mine] for k, v in kept.items()}
                    folder, label = report.out / "recordings", f"{agent}-{setting}"
                    written = record_episodes(folder, [episodes[rows[j][0]] for j in mine], houses, one, label)
                    print("  wrote " + ", ".join(str(p) for p in written))
            report.write(final=False)
    return report.write()


def run_program(
    c: EvalConfig, group, names, setting, episodes, houses, parts, shape, each_batch=None, rows=()
) -> tuple[dict, dict, dict]:
    """One compiled program: every agent of ``group`` on every episode in one
    setting (the noisy one with visual odometry), episode by episode;
    ``parts``: (the simulator's config, text table, OVG spec, room
    knowledge); ``each_batch`` sees the results so far. ``rows``: the
    recorded (episode, agent) pairs, whose every step the program also keeps
    (``nav_trace``, from the first batch; ``_recorded_rows``). Returns
    (results, timing, the recorded rows' ``recording_of``, in ``rows``' order)."""
    cfg, table, spec, rooms = parts
    noise = 1.0 if setting == "noisy" else 0.0
    estimator, vo_stats = None, None
    if setting == "noisy":
        estimator, vo_stats = make_odometry(c.odometry, cfg.camera)
    make_policy, make_inputs = make_agents(group, cfg, table, spec, c.models, c.detector_spec, rooms)
    from ovgjax.viz.episode import nav_trace_of, recording_of

    jobs = [e for e in episodes for _ in group]
    slots = [i * len(group) + g for i, g in rows]
    kept: dict = {}

    def keep(out):
        if slots and not kept:  # the first batch holds every recorded row (record_fits)
            kept.update(recording_of(out, slots))
        return keep_ovg_agent(out)

    bar = Progress(len(jobs), ", ".join(names))
    t0 = time.perf_counter()
    batch = min(c.batch, len(jobs))  # no padding beyond one batch
    res = run_episodes(
        jobs,
        houses,
        cfg,
        make_policy,
        make_inputs,
        c.max_steps,
        batch,
        noise=noise,
        seed=c.seed,
        pose_estimator=estimator,
        keep=None if group == ["frontier"] else keep,
        trace=None if not rows else nav_trace_of(slots),
        progress=lambda d, t: bar.update(d),
        shape=shape,
        each_batch=each_batch,
        decide_share=c.decide_share or None,
    )
    bar.close()
    dt = time.perf_counter() - t0
    waits = float(res["waits"].sum())
    steps = float(agent_steps(res["stop_step"], res["waits"], c.max_steps).sum())
    timing = {
        "seconds": dt,
        "env_steps": steps,
        "env_steps_per_s": steps / dt,
        "batch": batch,
        "program": names,
        "decide_share": c.decide_share,
        "renderer": c.renderer,
        "waits": waits,
        "episodes_that_waited": int((res["waits"] > 0).sum()),
    }
    if vo_stats is not None:
        timing["visual_odometry"] = dict(vo_stats)
        print(
            f"  visual odometry ({c.odometry}): {vo_stats['seconds']:.1f} s of {dt:.1f} s on the host, "
            f"{vo_stats['frames']} frame pairs, {vo_stats['fallbacks']} fell back to the action"
        )
    elif "odometry_moves" in res:
        moves, fell = int(res["odometry_moves"].sum()), int(res["odometry_fallbacks"].sum())
        timing["visual_odometry"] = {"kind": c.odometry, "frames": moves, "fallbacks": fell}
        print(f"  {c.odometry} odometry on the device: {moves} frame pairs, {fell} fell back to the action")
    print(f"  {steps:.0f} env-steps in {dt:.1f} s ({steps / dt:.1f}/s, compile included), batch {batch}", flush=True)
    if c.decide_share:
        print(
            f"  decision slots {c.decide_share:g} of the batch: {timing['episodes_that_waited']} of "
            f"{len(jobs)} episodes waited, {waits:.0f} steps in all ({waits / max(steps + waits, 1):.2%} of the steps)"
        )
    return res, timing, kept


def _recorded_rows(c: EvalConfig, group: list[str], recorded: list[str], n: int) -> list[tuple[int, int]]:
    """(episode, agent index in ``group``) of each recorded environment, in
    the order of their rows in the first batch (row = episode x agents +
    agent, ``make_agents``); none for the frontier explorer."""
    if not c.record or group == ["frontier"]:
        return []
    return [(i, g) for i in range(min(c.record, n)) for g, a in enumerate(group) if a in recorded]
