"""Data parallelism on forced CPU devices equals one device."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).with_name("sharded_check.py")


@pytest.mark.parametrize("n", [2, 4, 8])
def test_sharded_training_equals_one_device(n):
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n}", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, str(SCRIPT)], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["devices"] == n
    assert res["max_param_diff"] < 1e-5, res
    # Each device holds 1/n of the batch of 8.
    assert len(res["shards"]) == n and all(s[0] == 8 // n for s in res["shards"])
