"""MJX-Warp's ray caster against ovgjax's JAX kernel (needs the ``warp``
extra; skipped without it, since ``make test`` does not install it)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.sim.render import CameraSpec, panorama_offsets, panorama_view_spec, render_panorama, render_view
from ovgjax.sim.warp_render import available, make_warp_views
from ovgjax.testing import tiny_house_poses

pytestmark = pytest.mark.skipif(not available(), reason="MJX's Warp implementation is not installed (ovgjax[warp])")


def _assert_views_agree(got, want, depth_atol):
    """Depth within ``depth_atol`` m, every id image equal, RGB equal but for
    pixels whose hit point lies within float32 rounding of a texture edge."""
    np.testing.assert_allclose(np.asarray(got.depth), np.asarray(want.depth), atol=depth_atol, rtol=0)
    for name in ("semantic", "instance", "material"):
        np.testing.assert_array_equal(np.asarray(getattr(got, name)), np.asarray(getattr(want, name)), name)
    rgb_off = np.any(np.asarray(got.rgb) != np.asarray(want.rgb), -1)
    assert rgb_off.mean() < 1e-4, rgb_off.mean()
    assert np.abs(np.asarray(got.rgb, int) - np.asarray(want.rgb, int)).max() <= 8
    assert (np.asarray(got.instance) > 0).mean() > 0.9  # the views see the houses, not the void


def test_warp_views_equal_the_jax_kernel_front_and_panorama_in_different_houses_per_world():
    """One tiny house per world: the default 160x120 front camera and the
    12-view panorama (twelve cameras per world sharing its BVH)."""
    scenes, poses = tiny_house_poses(2, 3)
    scene = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *scenes)
    poses = jnp.asarray(poses, jnp.float32)
    cam, pano = CameraSpec(), panorama_view_spec()
    want = jax.jit(jax.vmap(lambda sc, p: render_view(sc, p, cam, 32, 16)))(scene, poses)
    got = jax.jit(make_warp_views(96, cam, len(scenes)))(scene, poses)
    _assert_views_agree(jax.tree_util.tree_map(lambda x: x[:, 0], got), want, 1e-5)
    want = jax.jit(jax.vmap(lambda sc, p: render_panorama(sc, p[:2], p[2], pano, 32, 16)))(scene, poses)
    got = jax.jit(make_warp_views(96, pano, len(scenes), panorama_offsets()))(scene, poses)
    _assert_views_agree(got, want, 2e-5)


def test_an_evaluation_on_the_warp_renderer_equals_the_jax_one(tmp_path):
    """``ovgjax eval --renderer warp``: the rollout (gated panoramas at the
    decisions, the front camera every step) gives every episode's result as
    ``--renderer jax`` does, on the tiny preset."""
    from ovgjax.cli.eval import evaluate_command

    results = {}
    for name in ("jax", "warp"):
        out = tmp_path / name
        evaluate_command(
            ["--preset", "tiny", "--agents", "random,oracle", "--max-episodes", "3", "--small-cameras"]
            + ["--max-steps", "40", "--renderer", name, "--out", str(out)]
        )
        results[name] = json.loads((out / "eval.json").read_text())
    jax_run, warp_run = results["jax"], results["warp"]
    assert warp_run["timings"]["random"]["renderer"] == "warp"
    # Per agent: each episode's success and SPL, the failure causes, the online NRS, ...
    for agent in ("random", "oracle"):
        assert warp_run["summaries"][agent] == jax_run["summaries"][agent], agent
    assert warp_run["paired"] == jax_run["paired"]


def test_collection_on_the_warp_renderer_stores_the_jax_ones_graphs(tmp_path):
    """``ovgjax generate ovgs --renderer warp``: oracle and random-subgoal
    episodes on the tiny preset store the same trajectories, array for array."""
    from ovgjax.cli.dataset import generate_ovgs
    from ovgjax.dataset.storage import load_store

    stores = {}
    for name in ("jax", "warp"):
        out = tmp_path / name
        generate_ovgs(
            ["--preset", "tiny", "--small-cameras", "--policy", "oracle:0.5,random:0.5", "--max-nodes", "24"]
            + ["--max-steps", "30", "--batch", "4", "--max-episodes", "4", "--renderer", name, "--out", str(out)]
        )
        stores[name] = load_store(out / "train")[0]
    want, got = stores["jax"], stores["warp"]
    leaves = jax.tree_util.tree_leaves_with_path(want)
    assert leaves and any(np.asarray(x).size for _, x in leaves)
    for (path, a), b in zip(leaves, jax.tree_util.tree_leaves(got)):
        np.testing.assert_array_equal(np.asarray(b), np.asarray(a), jax.tree_util.keystr(path))
