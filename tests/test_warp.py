"""MJX-Warp's batch renderer against ovgjax's JAX kernel (needs the ``warp``
extra; skipped without it, since ``make test`` does not install it)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ovgjax.sim.render import CameraSpec, render_view
from ovgjax.sim.warp_render import available, box_ids, make_warp_front
from ovgjax.testing import tiny_house_poses

pytestmark = pytest.mark.skipif(not available(), reason="MJX's Warp implementation is not installed (ovgjax[warp])")


def test_warp_front_camera_equals_the_jax_kernel_in_different_houses_per_world():
    """One tiny house per world, the default 160x120 camera: depth within
    1e-5 m and the same semantic, instance and material ids at every pixel."""
    cam = CameraSpec()
    scenes, poses = tiny_house_poses(2, 3)
    scene = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *scenes)
    poses = jnp.asarray(poses, jnp.float32)
    want = jax.jit(jax.vmap(lambda sc, p: render_view(sc, p, cam, 32, 16)))(scene, poses)
    depth, box = jax.jit(make_warp_front(96, cam, len(scenes)))(scene, poses)
    np.testing.assert_allclose(np.asarray(depth), np.asarray(want.depth), atol=1e-5, rtol=0)
    for name, got in zip(("semantic", "instance", "material"), box_ids(scene, box)):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(getattr(want, name)), name)
    assert (np.asarray(box) >= 0).mean() > 0.9  # the views see the houses, not the void
