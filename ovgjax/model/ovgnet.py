"""OVGNet: a GCN over the OVG that predicts each node's object value.

    H_0 = phi (the node's 12 visual placeholders, flattened; or, with
          ``slot_width``, the shared slot encoder's pooled output)
    H_i = relu(norm(A_hat H_{i-1} W_i + b_i)) [+ H_{i-1}]   i = 1..m
    z_i = FCN_i(concat(H_i, psi, mu))                      (the per-layer FCN)
    v_hat = sigmoid(FCN_out(concat(z_1, ..., z_m)))

The edge weight of an edge of length d metres is sigmoid(1 / d), plus
self-loops of weight 1 on valid nodes. ``edge_weight="symmetric"`` (the
default) normalises it, A_hat = D^-1/2 (A + I) D^-1/2 with D the weighted
degree; ``"sigmoid_plus_i"`` uses A + I as it is, as the reference code
does. Padding nodes have no edges and no self-loop, so they never enter an
aggregation, and their output is 0.

The defaults are a lean OVGNet: no normalisation or residual, a one-layer
per-hop FCN, a two-layer output FCN. The reference code's larger variant is
configuration: ``residual`` (H_i adds H_{i-1} from the second layer on),
``norm="layer"`` (LayerNorm over features with a learned gain and offset: it
needs no batch statistics, so one node's output never depends on the other
graphs of a batch), ``head_depth`` / ``head_width``, ``out_depth`` /
``out_hidden`` and ``dropout`` (on the output FCN's hidden layers, in
training only: pass a key to :func:`apply`). Parameters are a plain dict of
arrays; the static configuration is a frozen dataclass. With
``compute_dtype=bfloat16`` the matrix products run in bf16 while parameters,
the normalisation and the output stay float32.

Two options read the inputs so that the start's heading does not matter
(the placeholders are slots of global heading in the start frame, whose
heading is the episode's arbitrary first one):

- ``slot_width`` > 0: one encoder shared by the 12 placeholders,
  relu(phi_k W + b) for each observed slot k, pooled over the node's
  observed slots by mean and max (H_0 = [mean, max], 2 * slot_width); psi
  enters the per-hop FCNs pooled the same way ([max, mean] over observed
  slots) instead of slot by slot. The slots differ only by heading, so one
  encoder sees twelve times the examples of one of twelve.
- ``positions``: which geometry of mu the model reads (``MU_GEOMETRY``
  columns of ``ovgjax.perception.info_feature``): ``"xy"`` the position in
  the start frame (the paper's), ``"distances"`` the distance from the
  start and from the agent's node instead, ``"both"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ovgjax.config import LOSS

# The geometry columns ahead of the goal embedding in mu (``ovgjax.perception.info_feature``:
# x, y, visited, distance from the start, distance from the agent's node).
MU_GEOMETRY = 5
POSITIONS = ("xy", "distances", "both")
_POSITION_COLUMNS = {"xy": (0, 1), "distances": (3, 4), "both": (0, 1, 3, 4)}


REFERENCE_MODEL = {
    "residual": True,
    "norm": "layer",
    "head_depth": 3,
    "head_width": 512,
    "out_depth": 4,
    "dropout": 0.5,
    "edge_weight": "sigmoid_plus_i",
}
"""The fields in which the reference code's OVGNet differs from the paper's
(``OVGNetConfig.reference``; its training also detaches the neighbour in the
adjacency loss, ``TrainConfig.stop_neighbour``)."""


@dataclass(frozen=True)
class OVGNetConfig:
    """Static OVGNet settings.

    Attributes:
      visual_dim: size of phi per node (P * D); psi_dim, mu_dim: sizes of psi
      and mu; num_layers: m; width: GCN width; head_width: per-layer FCN width;
      out_hidden: hidden width of the output FCN; use_visual, use_commonsense:
      ablation switches (a switched-off input is zeroed); compute_dtype:
      ``"float32"`` or ``"bfloat16"``; residual, norm (``"none"`` or
      ``"layer"``), head_depth (layers of each per-hop FCN), out_depth
      (layers of the output FCN, the last of width 1), dropout (rate on the
      output FCN's hidden layers in training), edge_weight
      (``"symmetric"`` or ``"sigmoid_plus_i"``), placeholders (P, the slots
      of ``visual_dim`` = P * D), slot_width (0: off), positions: module doc.
    """

    visual_dim: int
    psi_dim: int
    mu_dim: int
    num_layers: int = 10  # the paper's OVGNet: 10 GCN layers of width 512
    width: int = 512
    head_width: int = 128
    out_hidden: int = 256
    use_visual: bool = True
    use_commonsense: bool = True
    compute_dtype: str = "float32"
    residual: bool = False
    norm: str = "none"
    head_depth: int = 1
    out_depth: int = 2
    dropout: float = 0.0
    edge_weight: str = "symmetric"
    placeholders: int = 12
    slot_width: int = 0
    positions: str = "xy"

    def __post_init__(self):
        choices = {
            "norm": ("none", "layer"),
            "edge_weight": ("symmetric", "sigmoid_plus_i"),
            "compute_dtype": ("float32", "bfloat16"),
            "positions": POSITIONS,
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"OVGNetConfig.{name}={getattr(self, name)!r}; choose from {', '.join(allowed)}")
        if self.head_depth < 1 or self.out_depth < 2 or self.num_layers < 1:
            raise ValueError(
                f"OVGNetConfig: num_layers >= 1, head_depth >= 1 and out_depth >= 2 are needed, got "
                f"{self.num_layers}, {self.head_depth}, {self.out_depth}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"OVGNetConfig.dropout={self.dropout}; it must lie in [0, 1)")
        if self.placeholders < 1 or self.visual_dim % self.placeholders or self.slot_width < 0:
            raise ValueError(
                f"OVGNetConfig: visual_dim ({self.visual_dim}) must split into placeholders "
                f"({self.placeholders}) and slot_width must be >= 0, got {self.slot_width}"
            )
        if self.mu_dim < MU_GEOMETRY:
            raise ValueError(f"OVGNetConfig.mu_dim={self.mu_dim}; mu holds at least the {MU_GEOMETRY} geometry columns")

    @classmethod
    def reference(cls, visual_dim: int, psi_dim: int, mu_dim: int, **changes) -> OVGNetConfig:
        """The reference code's larger OVGNet (``REFERENCE_MODEL``): residual
        GCN layers with layer norm, 3-layer 512-wide per-hop FCNs, a 4-layer
        output FCN with dropout 0.5, sigmoid(1/d) + I edge weights; ``changes``
        set any field, a preset's included."""
        return cls(visual_dim, psi_dim, mu_dim, **{**REFERENCE_MODEL, **changes})

    @property
    def input_dim(self) -> int:
        """Width of H_0: the flattened placeholders, or the pooled slot encoder."""
        return 2 * self.slot_width if self.slot_width else self.visual_dim

    @property
    def side_dim(self) -> int:
        """Width of the side input of each per-hop FCN (psi, mu)."""
        return (2 if self.slot_width else self.psi_dim) + self.mu_dim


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
    """Parameters of OVGNet (a dict of dicts of float32 arrays).

    ``gcn``, ``head`` (each per-hop FCN's first layer), ``out1`` and
    ``out2`` always; ``norm`` (gain, offset per layer), ``head_more`` and
    ``out_more`` (the further layers) and ``slot`` (the shared slot
    encoder) only where the configuration has them.
    """
    keys = iter(jax.random.split(key, 2 * cfg.num_layers * cfg.head_depth + cfg.out_depth + 3))
    side = cfg.side_dim
    params = {"gcn": [], "head": []}
    if cfg.slot_width:
        params["slot"] = _dense_init(next(keys), cfg.visual_dim // cfg.placeholders, cfg.slot_width)
    for i in range(cfg.num_layers):
        n_in = cfg.input_dim if i == 0 else cfg.width
        params["gcn"].append(_dense_init(next(keys), n_in, cfg.width))
        params["head"].append(_dense_init(next(keys), cfg.width + side, cfg.head_width))
    if cfg.head_depth > 1:
        params["head_more"] = [
            [_dense_init(next(keys), cfg.head_width, cfg.head_width) for _ in range(cfg.head_depth - 1)]
            for _ in range(cfg.num_layers)
        ]
    if cfg.norm == "layer":
        params["norm"] = [
            {"gain": jnp.ones(cfg.width, jnp.float32), "offset": jnp.zeros(cfg.width, jnp.float32)}
            for _ in range(cfg.num_layers)
        ]
    params["out1"] = _dense_init(next(keys), cfg.num_layers * cfg.head_width, cfg.out_hidden)
    if cfg.out_depth > 2:
        params["out_more"] = [_dense_init(next(keys), cfg.out_hidden, cfg.out_hidden) for _ in range(cfg.out_depth - 2)]
    params["out2"] = _dense_init(next(keys), cfg.out_hidden, 1)
    return params


def normalised_adjacency(edges: jax.Array, valid: jax.Array, edge_weight: str = "symmetric") -> jax.Array:
    """float32[..., N, N] A + I with A = sigmoid(1/d) on edges, normalised to
    D^-1/2 (A + I) D^-1/2 unless ``edge_weight == "sigmoid_plus_i"``."""
    real = (edges > 0) & valid[..., :, None] & valid[..., None, :]
    a = jnp.where(real, jax.nn.sigmoid(1.0 / jnp.where(real, edges, 1.0)), 0.0)
    eye = jnp.eye(edges.shape[-1], dtype=bool)
    a = a + jnp.where(eye & valid[..., :, None], 1.0, 0.0)
    if edge_weight == "sigmoid_plus_i":
        return a
    deg = a.sum(-1)
    inv = jnp.where(deg > 0, 1.0 / jnp.sqrt(jnp.maximum(deg, 1e-12)), 0.0)
    return inv[..., :, None] * a * inv[..., None, :]


def _layer_norm(x: jax.Array, p: dict) -> jax.Array:
    x32 = x.astype(jnp.float32)
    mean = x32.mean(-1, keepdims=True)
    var = ((x32 - mean) ** 2).mean(-1, keepdims=True)
    return ((x32 - mean) * jax.lax.rsqrt(var + 1e-5) * p["gain"] + p["offset"]).astype(x.dtype)


def apply(params: dict, batch: GraphBatch, cfg: OVGNetConfig, key: jax.Array | None = None) -> jax.Array:
    """Predicted object values float32[B, N] (0 on padding nodes).

    ``key`` turns on the output FCN's dropout (training); None (inference)
    runs without it.
    """
    dt = jnp.bfloat16 if cfg.compute_dtype == "bfloat16" else jnp.float32
    valid = batch.valid
    adj = normalised_adjacency(batch.edges, valid, cfg.edge_weight).astype(dt)
    mask = valid[..., None]
    dense = lambda x, p: x @ p["w"].astype(dt) + p["b"].astype(dt)
    h = jnp.where(mask, batch.visual, 0.0) * (1.0 if cfg.use_visual else 0.0)
    psi = batch.psi * (1.0 if cfg.use_commonsense else 0.0)
    if cfg.slot_width:
        seen = jnp.any(batch.visual.reshape(*valid.shape, cfg.placeholders, -1) != 0, -1) & mask
        h, psi = _pooled_slots(params["slot"], h.astype(dt), psi, seen, cfg, dense)
        h = h * (1.0 if cfg.use_visual else 0.0)  # no "which slots were seen" without the visual input
    side = jnp.where(mask, jnp.concatenate([psi, _positions(batch.mu, cfg.positions)], -1), 0.0).astype(dt)
    h = h.astype(dt)
    heads = []
    for i, (layer, head) in enumerate(zip(params["gcn"], params["head"])):
        z = jnp.einsum("bij,bjf->bif", adj, h @ layer["w"].astype(dt)) + layer["b"].astype(dt)
        if cfg.norm == "layer":
            z = _layer_norm(z, params["norm"][i])
        z = jax.nn.relu(z)
        h = jnp.where(mask, z + h if cfg.residual and i > 0 else z, 0)
        z = jax.nn.relu(dense(jnp.concatenate([h, side], -1), head))
        for extra in params.get("head_more", [[]] * cfg.num_layers)[i]:
            z = jax.nn.relu(dense(z, extra))
        heads.append(z)
    hidden = jnp.concatenate(heads, -1)
    keys = (
        [None] * (cfg.out_depth - 1)
        if key is None or cfg.dropout == 0
        else list(jax.random.split(key, cfg.out_depth - 1))
    )
    for p, k in zip([params["out1"], *params.get("out_more", [])], keys):
        hidden = jax.nn.relu(dense(hidden, p))
        if k is not None:
            keep = jax.random.bernoulli(k, 1.0 - cfg.dropout, hidden.shape)
            hidden = jnp.where(keep, hidden / (1.0 - cfg.dropout), 0).astype(dt)
    out = (hidden @ params["out2"]["w"].astype(dt)).astype(jnp.float32)[..., 0] + params["out2"]["b"][0]
    return jnp.where(valid, jax.nn.sigmoid(out), 0.0)


def _positions(mu: jax.Array, positions: str) -> jax.Array:
    """mu with the geometry columns the model does not read zeroed (``positions``)."""
    keep = jnp.zeros(mu.shape[-1], bool).at[jnp.asarray(_POSITION_COLUMNS[positions])].set(True)
    keep = keep.at[2].set(True).at[MU_GEOMETRY:].set(True)  # the visited flag and the goal
    return jnp.where(keep, mu, 0.0)


def _pooled_slots(p: dict, visual: jax.Array, psi: jax.Array, seen: jax.Array, cfg: OVGNetConfig, dense):
    """(H_0 [B, N, 2 * slot_width], pooled psi [B, N, 2]): the shared slot
    encoder over each node's observed placeholders (``seen`` bool[B, N, P]),
    pooled by mean and max (0 for a node with none observed)."""
    b, n = visual.shape[:2]
    slots = visual.reshape(b, n, cfg.placeholders, -1)
    count = jnp.maximum(seen.sum(-1, keepdims=True), 1).astype(jnp.float32)
    e = jnp.where(seen[..., None], jax.nn.relu(dense(slots, p)), 0).astype(jnp.float32)
    mean = e.sum(-2) / count
    top = jnp.where(seen.any(-1, keepdims=True), jnp.where(seen[..., None], e, -jnp.inf).max(-2), 0.0)
    psi_seen = psi.reshape(b, n, cfg.placeholders, -1).mean(-1)  # per slot (per-phrase psi averaged)
    psi_max = jnp.where(seen.any(-1), jnp.where(seen, psi_seen, -jnp.inf).max(-1), 0.0)
    psi_mean = jnp.where(seen, psi_seen, 0.0).sum(-1) / count[..., 0]
    return jnp.concatenate([mean, top], -1), jnp.stack([psi_max, psi_mean], -1)


class LossParts(NamedTuple):
    """total = alpha * l2 + beta * adj (float32[] each)."""

    total: jax.Array
    l2: jax.Array
    adj: jax.Array


def loss(
    v_hat: jax.Array,
    v: jax.Array,
    edges: jax.Array,
    valid: jax.Array,
    alpha: jax.Array | float = LOSS.alpha,
    beta: jax.Array | float = LOSS.beta,
    stop_neighbour: bool = False,
) -> LossParts:
    """alpha * L2 + beta * L_adj over valid nodes and real edges of a batch.

    L2 = mean over valid nodes of (v_hat - v)^2; L_adj = mean over ordered
    pairs (i, k) of real edges of ((v_i - v_k) - (v_hat_i - v_hat_k))^2 (each
    undirected edge counted in both directions, as the sum over k in Adj(i)
    does). ``alpha`` and ``beta`` may be traced (sweeps vmap over them).
    ``stop_neighbour`` stops the gradient through the neighbour's v_hat_k,
    as the reference code does (the value is the same).

    Args:
      v_hat, v: float32[B, N]; edges: float32[B, N, N] lengths (0 = none);
      valid: bool[B, N].
    """
    sq = jnp.where(valid, (v_hat - v) ** 2, 0.0)
    l2 = sq.sum() / jnp.maximum(valid.sum(), 1)
    real = (edges > 0) & valid[..., :, None] & valid[..., None, :]
    dv = v[..., :, None] - v[..., None, :]
    neighbour = jax.lax.stop_gradient(v_hat) if stop_neighbour else v_hat
    dh = v_hat[..., :, None] - neighbour[..., None, :]
    adj = jnp.where(real, (dv - dh) ** 2, 0.0).sum() / jnp.maximum(real.sum(), 1)
    return LossParts(alpha * l2 + beta * adj, l2, adj)


def rank_loss(v_hat: jax.Array, v: jax.Array, cand: jax.Array, temperature: float = 0.02) -> jax.Array:
    """A listwise ranking term over each graph's candidates: the cross-entropy
    of softmax(v_hat / T) against softmax(v / T) over the candidates (both
    float32[B, N], ``cand`` bool[B, N]), averaged over the graphs with at
    least two candidates (0 with none). It asks for what the planner uses,
    the order of the candidates within a graph, which the L2 term weighs
    little when most of the values' spread is between graphs. T = 0.02 is
    0.6 m of geodesic distance at d_max = 30 m."""
    neg = jnp.float32(-1e9)
    target = jax.nn.softmax(jnp.where(cand, v / temperature, neg), axis=-1)
    logp = jax.nn.log_softmax(jnp.where(cand, v_hat / temperature, neg), axis=-1)
    per = -jnp.sum(jnp.where(cand, target * logp, 0.0), -1)
    many = cand.sum(-1) >= 2
    return jnp.where(many, per, 0.0).sum() / jnp.maximum(many.sum(), 1)
