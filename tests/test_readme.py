"""The README's Python example runs as written, and the oracle it runs
reaches the goals by short paths and keeps each environment's path its own
(the batched rollout's end-to-end check)."""

import contextlib
import io
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ovgjax.eval import episode_metrics, field_at
from ovgjax.nav import OracleInputs
from ovgjax.rollout import batch_inputs
from ovgjax.sim import SimParams


def test_the_readme_example_runs_and_reports_the_metrics():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 1, "the README has one Python example"
    assert len(blocks[0].strip().splitlines()) <= 16
    out = io.StringIO()
    scope: dict = {}
    with contextlib.redirect_stdout(out):
        exec(compile(blocks[0], "README.md", "exec"), scope)
    m = scope["m"]
    assert m.success.shape == (4,) and m.spl.shape == (4,)
    assert float(m.success.mean()) >= 0.75 and float(m.spl.min()) >= 0.0
    # The example's compiled rollout on every validation episode, four at a time (the
    # fields padded to the example's shape, so nothing compiles again): the oracle
    # follows the geodesic field to nearly every goal, on short paths.
    episodes, houses, cfg, run = (scope[k] for k in ("episodes", "houses", "cfg", "run"))
    shape = scope["fields"].shape[1:]
    success, spl = [], []
    for s in range(0, len(episodes), 4):
        part = episodes[s : s + 4]
        scenes, starts, fields, t = batch_inputs(part, houses, cfg, shape)
        out4 = run(
            scenes, starts, SimParams(jnp.zeros(4), jnp.zeros(4)), OracleInputs(fields, starts), jax.random.key(0)
        )
        final = jax.vmap(lambda f, xy: field_at(f, xy, t.origin_xy, t.cell_size_m))(fields, out4.final.pose[:, :2])
        got = episode_metrics(out4.stopped, final, jnp.array([e.geodesic_distance_m for e in part]), out4.travelled_m)
        if s == 0:
            first = out4
        success.append(np.asarray(got.success))
        spl.append(np.asarray(got.spl))
        # Travelled distance is the sum of the recorded steps.
        steps = np.linalg.norm(np.diff(np.asarray(out4.poses)[:, :, :2], axis=0), axis=-1).sum(0)
        np.testing.assert_allclose(steps, np.asarray(out4.travelled_m), rtol=1e-4, atol=1e-4)
    # The first four in another order: each environment's path is its own, to the bit (the
    # per-environment keys stay with the positions, but with noise off nothing depends on them).
    # A batch of one is another XLA program whose contact solver rounds differently (measured
    # up to 2.4e-4 rad of heading), so it is not compared.
    order = np.array([2, 0, 3, 1])
    part = [episodes[i] for i in order]
    scenes, starts, fields, _ = batch_inputs(part, houses, cfg, shape)
    again = run(scenes, starts, SimParams(jnp.zeros(4), jnp.zeros(4)), OracleInputs(fields, starts), jax.random.key(0))
    back = np.argsort(order)
    np.testing.assert_array_equal(np.asarray(again.poses)[:, back], np.asarray(first.poses))
    np.testing.assert_array_equal(np.asarray(again.actions)[:, back], np.asarray(first.actions))
    np.testing.assert_array_equal(np.asarray(again.stop_step)[back], np.asarray(first.stop_step))
    success, spl = np.concatenate(success), np.concatenate(spl)
    assert success.mean() >= 0.9, success
    assert spl[success].mean() > 0.6
    assert re.fullmatch(r"SR \d\.\d\d, SPL \d\.\d\d\n", out.getvalue())
