"""Shared test set-up: CPU only, ovgjax's XLA settings, a persistent compilation cache, float32."""

import os
import re
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# XLA:CPU's classic emitters (ovgjax/__init__.py): the suite compiles far more than it runs.
os.environ.setdefault("OVGJAX_CPU_EMITTERS", "classic")

import jax  # noqa: E402
import pytest  # noqa: E402

import ovgjax  # noqa: E402, F401  (before JAX starts its backend)

_CACHE = Path(__file__).resolve().parents[1] / ".jax_cache"
jax.config.update("jax_compilation_cache_dir", str(_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

# OVGJAX_COMPILE_LOG=FILE: one JSON line per trace, lowering, backend compile and
# cache hit, with the test that paid for it (for finding the suite's slow compiles).
if os.environ.get("OVGJAX_COMPILE_LOG"):
    import json

    def _log_compile(event: str, secs: float, **kwargs) -> None:
        row = {"test": os.environ.get("PYTEST_CURRENT_TEST", ""), "event": event.rsplit("/", 1)[-1], "s": secs}
        with open(os.environ["OVGJAX_COMPILE_LOG"], "a") as f:
            f.write(json.dumps({**row, **kwargs}) + "\n")

    jax.monitoring.register_event_duration_secs_listener(_log_compile)

# The test files, slowest first (their seconds in `make test` at a7953e6, --durations=0). With
# `--dist loadfile --no-loadscope-reorder` (the Makefile's) the two workers take whole files in this
# order, so the longest starts at once and the short ones fill in at the end (pytest-xdist's own order,
# by number of tests, started test_train's 380 s late and left one worker idle for about 50 s).
_SLOWEST_FIRST = (
    "test_train.py",  # 383
    "test_nav.py",  # 275
    "test_sim.py",  # 114
    "test_dataset.py",  # 83
    "test_cli.py",  # 65
    "test_perception.py",  # 54
    "test_rollout.py",  # 33
    "test_ovg.py",  # 32
    "test_eval.py",  # 28
    "test_scene.py",  # 27
    "test_model.py",  # 26
    "test_readme.py",  # 24
    "test_sharding.py",  # 24
    "test_world.py",  # 18
)


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(_SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file keeps its order


@pytest.fixture(scope="session")
def readme_examples() -> list[str]:
    """The README's Python examples in order: the rollout (test_readme), then collect -> train -> eval (test_train)."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 2, "the README has two Python examples"
    return blocks
