"""The README's Python example runs as written."""

import contextlib
import io
import re
from pathlib import Path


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
    # The oracle follows the geodesic field: it reaches the goal in these small houses.
    assert float(m.success.mean()) >= 0.75 and float(m.spl.min()) >= 0.0
    assert re.fullmatch(r"SR \d\.\d\d, SPL \d\.\d\d\n", out.getvalue())
