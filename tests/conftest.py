"""Shared test set-up: CPU only, a persistent compilation cache, float32."""

import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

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
