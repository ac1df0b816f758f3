"""Sensing and actuation noise, from explicit PRNG keys (parameters: config).

**Actuation** (LoCoBot ILQR, as Habitat's PyRobot noisy controls): each action
draws a translation noise (forward, lateral) in the agent's frame and a
rotation noise from Gaussians with the configured means and variances,
truncated at ``truncate_sigma`` standard deviations, times the multiplier.
The translation noise takes the sign of the commanded translation and the
rotation noise that of the commanded rotation (zero counts as positive); the
forward component never cancels more than ``max_cancel`` of the commanded
translation. Forward actions use the ``forward`` model, turns the ``turn``
model; ``stop`` moves nothing.

**Depth** (Redwood): pixel jitter of ``jitter_px * k * N(0, 1)`` in each
image axis (nearest-pixel resampling), then disparity noise
``d' = bf * q / round((bf / d + sigma * k * N(0, 1)) * q)``; readings at or
beyond ``max_valid_m`` become 0. ``k`` is the multiplier; ``k = 0`` returns
the clean depth unchanged (quantisation included).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ovgjax.config import ACTIONS, ACTUATION_NOISE, DEPTH_NOISE, ActuationNoise, DepthNoise


def _truncated_normal(key, mean, var, truncate_sigma, shape=()):
    std = jnp.sqrt(jnp.asarray(var, jnp.float32))
    z = jax.random.truncated_normal(key, -truncate_sigma, truncate_sigma, shape, jnp.float32)
    return jnp.asarray(mean, jnp.float32) + std * z


def commanded_motion(action: jax.Array) -> jax.Array:
    """float32[3] (forward m, left m, yaw rad) an action commands before any
    noise: ``move_forward`` ``ACTIONS.forward_m`` ahead, the turns
    ``+-ACTIONS.turn_rad``, ``stop`` nothing."""
    forward = jnp.where(action == ACTIONS.move_forward, ACTIONS.forward_m, 0.0)
    yaw = jnp.where(
        action == ACTIONS.turn_left, ACTIONS.turn_rad, jnp.where(action == ACTIONS.turn_right, -ACTIONS.turn_rad, 0.0)
    )
    return jnp.stack([forward, jnp.zeros_like(forward), yaw]).astype(jnp.float32)


def actuation_noise(
    key: jax.Array, action: jax.Array, multiplier: jax.Array, noise: ActuationNoise = ACTUATION_NOISE
) -> tuple[jax.Array, jax.Array]:
    """Noise of one action.

    Args:
      key: PRNG key; action: int32[] action id; multiplier: float32[] (0 = off).

    Returns:
      (delta_body float32[2] metres (forward, lateral) to add to the commanded
      translation, delta_yaw float32[] radians to add to the commanded turn).
    """
    k_fwd, k_turn = jax.random.split(key)
    fwd = noise.forward
    trn = noise.turn
    t_f = _truncated_normal(k_fwd, fwd.trans_mean_m, fwd.trans_var_m2, noise.truncate_sigma, (2,))
    r_f = _truncated_normal(jax.random.fold_in(k_fwd, 1), fwd.rot_mean_rad, fwd.rot_var_rad2, noise.truncate_sigma)
    t_t = _truncated_normal(k_turn, trn.trans_mean_m, trn.trans_var_m2, noise.truncate_sigma, (2,))
    r_t = _truncated_normal(jax.random.fold_in(k_turn, 1), trn.rot_mean_rad, trn.rot_var_rad2, noise.truncate_sigma)
    is_fwd = action == ACTIONS.move_forward
    is_turn = (action == ACTIONS.turn_left) | (action == ACTIONS.turn_right)
    command = commanded_motion(action)
    command_t, command_r = command[0], command[2]
    trans = multiplier * jnp.where(is_fwd, t_f, t_t) * jnp.sign(command_t + 1e-8)
    trans = trans.at[0].set(jnp.maximum(trans[0], -noise.max_cancel * jnp.abs(command_t)))
    rot = multiplier * jnp.where(is_fwd, r_f, r_t) * jnp.sign(command_r + 1e-8)
    moving = is_fwd | is_turn
    return jnp.where(moving, trans, 0.0), jnp.where(moving, rot, 0.0)


def redwood_depth(
    key: jax.Array, depth: jax.Array, multiplier: jax.Array, noise: DepthNoise = DEPTH_NOISE
) -> jax.Array:
    """Redwood-style noisy depth: float32[..., H, W] metres in (one image, or
    a stack such as a panorama's views), the same shape out.

    Every normal the stack needs comes from one draw on ``key``: XLA:CPU
    compiles each draw's threefry hash as kernels of its own, and the three
    draws an image, from split keys, with a split a view, were a sixth of a
    rollout program's code (``docs/benchmarks.md``, "Compiling")."""
    hw = depth.shape[-2:]
    z = jax.random.normal(key, (3, *depth.shape)).reshape(3, -1, *hw)
    one = lambda z3, d: _redwood_image(z3, d, multiplier, noise)
    return jax.vmap(one, in_axes=(1, 0))(z, depth.reshape(-1, *hw)).reshape(depth.shape)


def _redwood_image(z: jax.Array, depth: jax.Array, multiplier: jax.Array, noise: DepthNoise) -> jax.Array:
    """One image's Redwood noise from its normals ``z`` float32[3, H, W]
    (column jitter, row jitter, disparity)."""
    h, w = depth.shape
    n_jx, n_jy, n_disp = z
    k = jnp.asarray(multiplier, jnp.float32)
    rows = jnp.arange(h)[:, None] + noise.jitter_px * k * n_jy
    cols = jnp.arange(w)[None, :] + noise.jitter_px * k * n_jx
    r = jnp.clip(jnp.round(rows), 0, h - 1).astype(jnp.int32)
    c = jnp.clip(jnp.round(cols), 0, w - 1).astype(jnp.int32)
    jittered = depth[r, c]
    bf, q = noise.baseline_focal, noise.quantisation
    disp = bf / jnp.maximum(jittered, 1e-6) + noise.disparity_sigma * k * n_disp
    steps = jnp.round(disp * q)
    noisy = jnp.where(steps > 0, bf * q / jnp.maximum(steps, 1e-6), 0.0)
    noisy = jnp.where(noisy >= noise.max_valid_m, 0.0, noisy)
    return jnp.where(k > 0, noisy, depth).astype(jnp.float32)
