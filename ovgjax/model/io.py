"""Trained OVGNet on disk: ``model.json`` (its configuration) and ``params.npz``.

Written by ``ovgjax train`` next to its checkpoint; read by ``ovgjax eval``.
Parameters are stored by their path in the parameter tree, so a file that
does not fit the configuration is reported by name, not loaded wrongly.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.files import read_json, read_npz, write_json, write_npz
from ovgjax.model import ovgnet
from ovgjax.model.ovgnet import MU_GEOMETRY, OVGNetConfig


def _key(path) -> str:
    return "/".join(str(getattr(p, "key", getattr(p, "idx", p))) for p in path)


def save_model(folder: str | Path, params: dict, cfg: OVGNetConfig) -> Path:
    """Write the model into ``folder`` (atomically per file)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    flat = {_key(p): np.asarray(x) for p, x in jax.tree_util.tree_flatten_with_path(params)[0]}
    write_npz(folder / "params.npz", flat)
    write_json(folder / "model.json", dataclasses.asdict(cfg))
    return folder


def _config(doc, path: Path, remedy: str) -> OVGNetConfig:
    """The OVGNetConfig a ``model.json`` document holds, every field checked
    against the type of its default; a ValueError names the file and field."""
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: not an OVGNet configuration (a JSON object is needed); {remedy}")
    fields = {f.name: f for f in dataclasses.fields(OVGNetConfig)}
    for name, value in doc.items():
        if name not in fields:
            raise ValueError(f"{path}: unknown field {name!r} of an OVGNet configuration; {remedy}")
        default = fields[name].default
        kind = type(default) if default is not dataclasses.MISSING else int
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        if kind is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not ok:
            raise ValueError(f"{path}: {name} must be {kind.__name__}, got {value!r}; {remedy}")
    try:
        cfg = OVGNetConfig(**doc)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: not an OVGNet configuration ({err}); {remedy}") from err
    feat = cfg.visual_dim // cfg.placeholders
    if cfg.mu_dim != MU_GEOMETRY + feat:
        raise ValueError(
            f"{path}: mu_dim {cfg.mu_dim} is not the {MU_GEOMETRY} geometry columns plus a {feat}-d goal "
            f"embedding (a model trained before mu held the distances from the start and the agent's node); "
            f"{remedy}"
        )
    return cfg


def load_model(folder: str | Path) -> tuple[dict, OVGNetConfig]:
    """(params, config) from a folder written by :func:`save_model`.

    Raises:
      ValueError: naming the file that is missing or does not match.
    """
    folder = Path(folder)
    cfg_path, par_path = folder / "model.json", folder / "params.npz"
    remedy = "train the model again with `ovgjax train`"
    doc = read_json(cfg_path, remedy)
    cfg = _config(doc, cfg_path, remedy)
    like = jax.eval_shape(lambda: ovgnet.init(jax.random.key(0), cfg))
    leaves, _ = jax.tree_util.tree_flatten_with_path(like)
    data = read_npz(par_path, remedy)
    out = []
    for path, leaf in leaves:
        k = _key(path)
        if k not in data or data[k].shape != leaf.shape:
            raise ValueError(f"{par_path}: parameter {k!r} missing or of the wrong shape for {cfg_path}; {remedy}")
        if not np.isfinite(data[k]).all():
            raise ValueError(f"{par_path}: parameter {k!r} holds non-finite values; {remedy}")
        out.append(jnp.asarray(data[k]))
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(like), out), cfg
