"""``ovgjax bench eval``: env-steps per second of the whole OVG-Nav loop.

The evaluation rollout (physics, front RGB-D and panorama, OVG update,
OVGNet, Dijkstra, the local map and FMM planner, the detector) at each batch
size, and the time of each stage measured on its own at the same batch
(jitted and vmapped alone, on states taken from a short run), as shares of
their sum. OVGNet has the paper's size (10 layers of width 512) with random
weights: the cost does not depend on them, since every branch is computed
every step. Batches 1 and 64 on a CPU and 256, 1024, 4096 on a GPU by
default.

The loop runs as ``ovgjax eval`` runs it: culled ray casting
(``SimConfig.render_candidates``) and gated decisions (``--decide-share``:
the panorama, the OVG update and OVGNet only for the environments deciding
at a step). ``--reference on`` also times the configuration they replaced
(every ray against every box, every stage for every environment every step)
in the same run and prints the loop's speed-up. Every episode starts at
step 0 with a decision, so a short gated run waits more than a long one
does (the waits are reported). ``--odometry depth`` (or ``sift``) runs the
loop noisy, as ``ovgjax eval --settings noisy`` does, with that pose
estimator, and times the estimator as a stage of its own. ``--renderers
jax,warp`` times the loop and its stages once with each ray caster
(``SimConfig.renderer``), the reference beside the first.

    ovgjax bench eval [--batches 1,64] [--scenes houses.npz]
"""

from __future__ import annotations

import dataclasses
import sys
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.bench import bench_parser, finish
from ovgjax.bench.sim import _start_poses, generate_scenes, load_scenes_npz
from ovgjax.benchmark import machine_info, markdown_table, time_call, write_json
from ovgjax.checks import add_graph_flags, fail_unwritable, positive_int, renderer_list
from ovgjax.geometry import world_to_start_frame
from ovgjax.kernels import dijkstra
from ovgjax.model import ovgnet
from ovgjax.model.ovgnet import OVGNetConfig
from ovgjax.nav.grow import arrive
from ovgjax.nav.local import NavSpec, plan_step
from ovgjax.nav.odometry import ODOMETRY_KINDS, make_odometry
from ovgjax.nav.ovgnav import NavInputs, make_ovgnav_policy
from ovgjax.nav.values import graph_batch, ovgnet_values
from ovgjax.ovg.graph import OVGSpec
from ovgjax.ovg.local_map import LocalMapSpec, fuse, observe
from ovgjax.perception.features import MU_GEOMETRY, goal_tables, make_encoder
from ovgjax.perception.text import text_table
from ovgjax.rollout import make_rollout
from ovgjax.sim import SimParams, load_scene, make_sim, sim_config


def _parser():
    parser = bench_parser(
        "eval",
        __doc__,
        "results/bench/eval.json",
        batches=None,
        steps=(None, "rollout steps timed"),
        repeats=3,
        budget_s=30.0,
        houses=8,
    )
    parser.add_argument("--scenes", default=None, help="scene arrays .npz (see bench sim --save-scenes)")
    parser.add_argument("--layers", type=positive_int, default=10, help="OVGNet GCN layers")
    parser.add_argument("--width", type=positive_int, default=512, help="OVGNet GCN width")
    add_graph_flags(parser)
    parser.add_argument(
        "--reference",
        choices=("on", "off"),
        default="on",
        help="also time the loop with every ray against every box and ungated decisions",
    )
    parser.add_argument(
        "--odometry",
        choices=("none", *ODOMETRY_KINDS),
        default="none",
        help="run the loop noisy with this pose estimator (none: clean, true poses) and time it as a stage",
    )
    parser.add_argument(
        "--small-cameras",
        action="store_true",
        help="the CPU studies' cameras (64x48 front, 16x24 panorama views; ovgjax eval --small-cameras)",
    )
    parser.add_argument(
        "--renderers",
        type=renderer_list,
        default=["jax"],
        help="comma-separated ray casters, each timing the loop once (jax, warp: MJX-Warp's, the warp extra)",
    )
    return parser


class _Agent(NamedTuple):
    """OVG-Nav with the benchmark's OVGNet (random weights) and its parts."""

    policy: object
    spec: OVGSpec
    nav: NavSpec
    encoder: object
    params: dict
    model: OVGNetConfig
    goals: object


def _agent(cfg, max_nodes: int, layers: int, width: int) -> _Agent:
    """OVG-Nav for the cameras of ``cfg`` with a random OVGNet of ``layers`` x ``width``."""
    table = text_table()
    spec = OVGSpec(max_nodes=max_nodes, feat_dim=table.dim, panorama_candidates=True)
    goals = goal_tables(table)
    model = OVGNetConfig(
        visual_dim=spec.num_placeholders * table.dim,
        psi_dim=spec.num_placeholders,
        mu_dim=MU_GEOMETRY + table.dim,
        num_layers=layers,
        width=width,
    )
    params = ovgnet.init(jax.random.key(0), model)
    encoder = make_encoder(table)
    nav = NavSpec()
    policy = make_ovgnav_policy(
        cfg.camera, encoder, ovgnet_values(params, model, goals), spec, nav=nav, pano_camera=cfg.panorama_view
    )
    return _Agent(policy, spec, nav, encoder, params, model, goals)


def _stages(sim, cfg, agent: _Agent, estimator, odometry: str, state, pstate, obs, keys) -> dict:
    """Each stage of the loop jitted and vmapped alone, with its arguments
    (states a few steps into a run): {name: (program, arguments)}."""
    _, spec, nav, encoder, params, model, goals = agent
    b = keys.shape[0]
    acts = jnp.ones(b, jnp.int32)

    def arrive_one(s, o, k):
        xy, h = world_to_start_frame(o.pose, s.inputs.start)
        return arrive(s.ovg, spec, LocalMapSpec(), cfg.camera, encoder, o, xy, h, k, s.t, s.t > 0)

    def plan_one(s, o):
        xy, h = world_to_start_frame(o.pose, s.inputs.start)
        pose = jnp.concatenate([xy - s.anchor, h[None]])
        m = fuse(s.nav_map, observe(o.front.depth, cfg.camera, nav.map, pose))
        return plan_step(m, nav, pose, s.ovg.pos[s.subgoal] - s.anchor, jnp.float32(nav.reach_m))

    stages = {
        "physics step": jax.jit(jax.vmap(sim.step)),
        "sensors (front + panorama)": jax.jit(sim.observe_batch),
        "OVG update (encode, expand, link)": jax.jit(jax.vmap(arrive_one)),
        "OVGNet": jax.jit(
            lambda s: ovgnet.apply(
                params,
                jax.vmap(lambda o, g: jax.tree_util.tree_map(lambda x: x[0], graph_batch(o, goals, g)))(
                    s.ovg, s.inputs.goal
                ),
                model,
            )
        ),
        "Dijkstra": jax.jit(
            jax.vmap(lambda s: dijkstra(jnp.where(s.ovg.edges > 0, s.ovg.edges, jnp.inf), s.ovg.valid, s.ovg.current))
        ),
        "local map + FMM planner": jax.jit(jax.vmap(plan_one)),
    }
    stage_args = {
        "physics step": (state, acts, keys),
        "sensors (front + panorama)": (state, keys),
        "OVG update (encode, expand, link)": (pstate, obs, keys),
        "OVGNet": (pstate,),
        "Dijkstra": (pstate,),
        "local map + FMM planner": (pstate, obs),
    }
    if estimator is not None:
        name = f"pose estimator ({odometry} odometry)"
        stages[name] = jax.jit(estimator.update)
        stage_args[name] = (estimator.init(state.pose, obs), obs, acts)
    return {name: (f, stage_args[name]) for name, f in stages.items()}


def _tables(results: list[dict]) -> tuple[str, str]:
    """The loop's table and the stages' table."""
    rows, srows = [], []
    for r in results:
        if "error" in r:
            rows.append([r["batch"], r["renderer"], r["error"], "-", "-", "-", "-"])
            continue
        ref = [r.get("reference_env_steps_per_s", "-"), f"{r['speedup']:.2f}x" if "speedup" in r else "-"]
        rows.append(
            [
                r["batch"],
                r["renderer"],
                r["env_steps_per_s"],
                1e3 * r["loop"]["median_s"] / r["steps"],
                f"{r['wait_share']:.1%}",
                *ref,
            ]
        )
        total = sum(s["median_s"] for s in r["stages"].values())
        srows += [
            [r["batch"], r["renderer"], name, 1e3 * s["median_s"], f"{s['median_s'] / total:.0%}"]
            for name, s in r["stages"].items()
        ]
    table_loop = markdown_table(
        [
            "batch",
            "ray caster",
            "env-steps/s",
            "ms per batched step",
            "steps waited",
            "reference env-steps/s",
            "speed-up",
        ],
        rows,
    )
    table_stages = markdown_table(["batch", "ray caster", "stage", "ms per batched step", "share"], srows)
    return table_loop, table_stages


def _time_loop(args, sim, reference, policy, estimator, steps: int, call_args: tuple):
    """(the loop's timing, its waits, the every-box ungated reference's timing
    or None without a ``reference``), or None where the batch ran out of memory."""
    try:
        run = make_rollout(sim, policy, steps, decide_share=args.decide_share or None, pose_estimator=estimator)
        # The untimed first call (compile and warm-up) also gives the waits.
        waits = int(run(*call_args, jax.random.key(1)).waits.sum())
        t_loop = time_call(lambda: run(*call_args, jax.random.key(1)), args.repeats, args.budget_s, warmup=0)
        t_ref = None
        if reference is not None:
            ref_run = make_rollout(reference, policy, steps, pose_estimator=estimator)
            t_ref = time_call(lambda: ref_run(*call_args, jax.random.key(1)), args.repeats, args.budget_s)
    except Exception as err:  # an out-of-memory batch is a result, not a crash
        if "RESOURCE_EXHAUSTED" not in str(err) and "out of memory" not in str(err).lower():
            raise
        return None
    return t_loop, waits, t_ref


def _loop_rows(args, cfg, scenes, batches, steps: int, agent: _Agent, estimator) -> list[dict]:
    """One row a batch and ray caster: the loop's env-steps/s beside the
    reference's (timed once a batch, with the first ray caster), then each
    stage on its own from states a few steps in (the rows so far are written
    to ``args.out`` as they come, marked partial)."""
    sims = {name: make_sim(dataclasses.replace(cfg, renderer=name)) for name in args.renderers}
    reference = make_sim(dataclasses.replace(cfg, render_candidates=0)) if args.reference == "on" else None
    loaded = [load_scene(s, cfg) for s in scenes]
    noise = 0.0 if estimator is None else 1.0
    results, reference_rate = [], {}
    for b, name in [(b, name) for b in batches for name in args.renderers]:
        print(f"batch {b}, {name} ray caster", file=sys.stderr, flush=True)
        sim = sims[name]
        env = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[loaded[i % len(loaded)] for i in range(b)])
        starts = jnp.asarray(_start_poses(scenes, b))
        inputs = NavInputs(jnp.arange(b, dtype=jnp.int32) % 21, starts, jnp.full((b, 8, 8), jnp.inf))
        params_sim = SimParams(jnp.full(b, noise), jnp.full(b, noise))
        row = {"batch": b, "steps": steps, "renderer": name}
        # The landed configuration is timed once per batch, beside the first ray caster.
        timed_reference = reference if name == args.renderers[0] else None
        timed = _time_loop(
            args, sim, timed_reference, agent.policy, estimator, steps, (env, starts, params_sim, inputs)
        )
        if timed is None:
            results.append({**row, "error": "out of memory"})
            continue
        t_loop, waits, t_ref = timed
        row["loop"] = t_loop
        # Steps spent waiting for a decision slot are not env-steps.
        row["env_steps_per_s"] = (b * steps - waits) / t_loop["median_s"]
        row["waits"] = waits
        row["wait_share"] = waits / (b * steps)
        if t_ref is not None:
            row["reference_loop"] = t_ref
            row["reference_env_steps_per_s"] = reference_rate[b] = b * steps / t_ref["median_s"]
        if b in reference_rate:
            row["speedup"] = row["env_steps_per_s"] / reference_rate[b]
        print(f"  loop: {row['env_steps_per_s']:.1f} env-steps/s; timing the stages", file=sys.stderr, flush=True)
        # The stages compile six more programs: keep the loop's figure if the run is stopped meanwhile.
        write_json(args.out, {"benchmark": "eval", "partial": True, "results": results + [row]})
        # States a few steps in, for the stages on their own.
        out = make_rollout(sim, agent.policy, 3)(env, starts, params_sim, inputs, jax.random.key(2))
        state, pstate = out.final, out.policy_state
        keys = jax.random.split(jax.random.key(3), b)
        obs = jax.jit(sim.observe_batch)(state, keys)
        stages = _stages(sim, cfg, agent, estimator, args.odometry, state, pstate, obs, keys)
        row["stages"] = {
            name: time_call(lambda f=f, a=a: f(*a), args.repeats, args.budget_s) for name, (f, a) in stages.items()
        }
        results.append(row)
        print(f"  {row['env_steps_per_s']:.1f} env-steps/s", file=sys.stderr, flush=True)
        write_json(args.out, {"benchmark": "eval", "partial": True, "results": results})
    return results


def main(argv: list[str] | None = None) -> dict:
    parser = _parser()
    args = parser.parse_args(argv)
    fail_unwritable(parser, "--out", args.out, folder=False)
    gpu = jax.default_backend() == "gpu"
    cfg = sim_config(args.small_cameras)
    scenes = load_scenes_npz(args.scenes) if args.scenes else generate_scenes(args.houses, cfg)
    batches = args.batches or ([256, 1024, 4096] if gpu else [1, 64])
    steps = args.steps or (16 if gpu else 4)
    agent = _agent(cfg, args.max_nodes, args.layers, args.width)
    estimator = None if args.odometry == "none" else make_odometry(args.odometry, cfg.camera)[0]
    results = _loop_rows(args, cfg, scenes, batches, steps, agent, estimator)
    table_loop, table_stages = _tables(results)
    machine = machine_info()
    print(
        f"\nmachine: {machine['processor']}, {machine['cpu_count']} cores, jax {machine['jax']} on "
        f"{machine['backend']} ({', '.join(machine['devices'])}); camera {cfg.camera.width}x{cfg.camera.height}, "
        f"panorama 12x{cfg.panorama_view.width}x{cfg.panorama_view.height}, {cfg.max_boxes} boxes, "
        f"OVG {agent.spec.max_nodes} nodes, OVGNet {args.layers}x{args.width}; {cfg.render_candidates} boxes per "
        f"image column, decision slots {args.decide_share:g} of the batch (reference: every box, every environment); "
        + ("clean, true poses" if estimator is None else f"noisy, {args.odometry} odometry")
    )
    print(table_loop)
    print("\nstages on their own:")
    print(table_stages)
    payload = {
        "benchmark": "eval",
        "odometry": args.odometry,
        "machine": machine,
        "results": results,
        "table": table_loop,
        "stage_table": table_stages,
    }
    finish(args.out, payload)
    return payload


if __name__ == "__main__":
    main()
