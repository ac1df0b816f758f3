"""The README's Python example runs as written, and the oracle it runs
reaches the goals by short paths (the batched rollout's end-to-end check)."""

import contextlib
import io
import re
from pathlib import Path

import numpy as np


def test_the_readme_example_runs_and_reports_the_metrics():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 1, "the README has one Python example"
    assert len(blocks[0].strip().splitlines()) <= 16
    out = io.StringIO()
    scope: dict = {}
    with contextlib.redirect_stdout(out):
        exec(compile(blocks[0], "README.md", "exec"), scope)
    m, rollout = scope["m"], scope["out"]
    assert m.success.shape == (4,) and m.spl.shape == (4,)
    # The oracle follows the geodesic field: it reaches the goal in these small houses, on short paths.
    assert float(m.success.mean()) >= 0.75 and float(m.spl.min()) >= 0.0
    success = np.asarray(m.success)
    assert float(np.asarray(m.spl)[success].mean()) > 0.6
    # Travelled distance is the sum of the recorded steps.
    steps = np.linalg.norm(np.diff(np.asarray(rollout.poses)[:, :, :2], axis=0), axis=-1).sum(0)
    np.testing.assert_allclose(steps, np.asarray(rollout.travelled_m), rtol=1e-4, atol=1e-4)
    assert re.fullmatch(r"SR \d\.\d\d, SPL \d\.\d\d\n", out.getvalue())
