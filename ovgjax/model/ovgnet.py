"""OVGNet: a GCN over the OVG that predicts each node's object value.

    H_0 = phi (the node's 12 visual placeholders, flattened)
    H_i = relu(A_hat H_{i-1} W_i + b_i)                 i = 1..m
    z_i = relu(concat(H_i, psi, mu) U_i + c_i)          (the per-layer FCN)
    v_hat = sigmoid(FCN_out(concat(z_1, ..., z_m)))

Adjacency normalisation (as the reference code): edge weight sigmoid(1 / d)
for an edge of length d metres, plus self-loops of weight 1 on valid nodes;
A_hat = D^-1/2 (A + I) D^-1/2 with D the weighted degree. Padding nodes have
no edges and no self-loop, so they never enter an aggregation, and their
output is 0. Parameters are a plain dict of arrays; the static configuration
is a frozen dataclass. With ``compute_dtype=bfloat16`` the matrix products run
in bf16 while parameters, the normalisation and the output stay float32.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import LOSS, OVGNET


@dataclass(frozen=True)
class OVGNetConfig:
    """Static OVGNet settings.

    Attributes:
      visual_dim: size of phi per node (P * D); psi_dim, mu_dim: sizes of psi
      and mu; num_layers: m; width: GCN width; head_width: per-layer FCN width;
      out_hidden: hidden width of the output FCN; use_visual, use_commonsense:
      ablation switches (a switched-off input is zeroed); compute_dtype:
      ``"float32"`` or ``"bfloat16"``.
    """

    visual_dim: int
    psi_dim: int
    mu_dim: int
    num_layers: int = OVGNET.num_layers
    width: int = OVGNET.width
    head_width: int = 128
    out_hidden: int = 256
    use_visual: bool = True
    use_commonsense: bool = True
    compute_dtype: str = "float32"


class GraphBatch(NamedTuple):
    """A batch of padded OVGs (B graphs of N nodes).

    Attributes:
      visual: float32[B, N, visual_dim]; psi: float32[B, N, psi_dim];
      mu: float32[B, N, mu_dim]; edges: float32[B, N, N] edge lengths (m, 0 =
      none); valid: bool[B, N].
    """

    visual: jax.Array
    psi: jax.Array
    mu: jax.Array
    edges: jax.Array
    valid: jax.Array


def _dense_init(key, n_in, n_out):
    scale = jnp.sqrt(2.0 / n_in)  # He initialisation for relu layers
    return {"w": scale * jax.random.normal(key, (n_in, n_out), jnp.float32), "b": jnp.zeros(n_out, jnp.float32)}


def init(key: jax.Array, cfg: OVGNetConfig) -> dict:
    """Parameters of OVGNet (a dict of dicts of float32 arrays)."""
    keys = jax.random.split(key, 2 * cfg.num_layers + 2)
    side = cfg.psi_dim + cfg.mu_dim
    params = {"gcn": [], "head": []}
    for i in range(cfg.num_layers):
        n_in = cfg.visual_dim if i == 0 else cfg.width
        params["gcn"].append(_dense_init(keys[2 * i], n_in, cfg.width))
        params["head"].append(_dense_init(keys[2 * i + 1], cfg.width + side, cfg.head_width))
    params["out1"] = _dense_init(keys[-2], cfg.num_layers * cfg.head_width, cfg.out_hidden)
    params["out2"] = _dense_init(keys[-1], cfg.out_hidden, 1)
    return params


def normalised_adjacency(edges: jax.Array, valid: jax.Array) -> jax.Array:
    """float32[..., N, N] D^-1/2 (A + I) D^-1/2 with A = sigmoid(1/d) on edges."""
    real = (edges > 0) & valid[..., :, None] & valid[..., None, :]
    a = jnp.where(real, jax.nn.sigmoid(1.0 / jnp.where(real, edges, 1.0)), 0.0)
    eye = jnp.eye(edges.shape[-1], dtype=bool)
    a = a + jnp.where(eye & valid[..., :, None], 1.0, 0.0)
    deg = a.sum(-1)
    inv = jnp.where(deg > 0, 1.0 / jnp.sqrt(jnp.maximum(deg, 1e-12)), 0.0)
    return inv[..., :, None] * a * inv[..., None, :]


def apply(params: dict, batch: GraphBatch, cfg: OVGNetConfig) -> jax.Array:
    """Predicted object values float32[B, N] (0 on padding nodes)."""
    dt = jnp.bfloat16 if cfg.compute_dtype == "bfloat16" else jnp.float32
    valid = batch.valid
    adj = normalised_adjacency(batch.edges, valid).astype(dt)
    mask = valid[..., None]
    h = jnp.where(mask, batch.visual, 0.0) * (1.0 if cfg.use_visual else 0.0)
    psi = batch.psi * (1.0 if cfg.use_commonsense else 0.0)
    side = jnp.where(mask, jnp.concatenate([psi, batch.mu], -1), 0.0).astype(dt)
    h = h.astype(dt)
    heads = []
    for layer, head in zip(params["gcn"], params["head"]):
        h = jax.nn.relu(jnp.einsum("bij,bjf->bif", adj, h @ layer["w"].astype(dt)) + layer["b"].astype(dt))
        h = jnp.where(mask, h, 0)
        z = jax.nn.relu(jnp.concatenate([h, side], -1) @ head["w"].astype(dt) + head["b"].astype(dt))
        heads.append(z)
    z = jnp.concatenate(heads, -1)
    hidden = jax.nn.relu(z @ params["out1"]["w"].astype(dt) + params["out1"]["b"].astype(dt))
    out = (hidden @ params["out2"]["w"].astype(dt)).astype(jnp.float32)[..., 0] + params["out2"]["b"][0]
    return jnp.where(valid, jax.nn.sigmoid(out), 0.0)


class LossParts(NamedTuple):
    """total = alpha * l2 + beta * adj (float32[] each)."""

    total: jax.Array
    l2: jax.Array
    adj: jax.Array


def loss(v_hat: jax.Array, v: jax.Array, edges: jax.Array, valid: jax.Array,
         alpha: jax.Array | float = LOSS.alpha, beta: jax.Array | float = LOSS.beta) -> LossParts:
    """alpha * L2 + beta * L_adj over valid nodes and real edges of a batch.

    L2 = mean over valid nodes of (v_hat - v)^2; L_adj = mean over ordered
    pairs (i, k) of real edges of ((v_i - v_k) - (v_hat_i - v_hat_k))^2 (each
    undirected edge counted in both directions, as the sum over k in Adj(i)
    does). ``alpha`` and ``beta`` may be traced (sweeps vmap over them).

    Args:
      v_hat, v: float32[B, N]; edges: float32[B, N, N] lengths (0 = none);
      valid: bool[B, N].
    """
    sq = jnp.where(valid, (v_hat - v) ** 2, 0.0)
    l2 = sq.sum() / jnp.maximum(valid.sum(), 1)
    real = (edges > 0) & valid[..., :, None] & valid[..., None, :]
    dv = v[..., :, None] - v[..., None, :]
    dh = v_hat[..., :, None] - v_hat[..., None, :]
    adj = jnp.where(real, (dv - dh) ** 2, 0.0).sum() / jnp.maximum(real.sum(), 1)
    return LossParts(alpha * l2 + beta * adj, l2, adj)
