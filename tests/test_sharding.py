"""Data parallelism on forced CPU devices equals one device."""

import json
import os
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).with_name("sharded_check.py")


def test_sharded_training_equals_one_device_on_2_4_and_8():
    """One process with 8 forced host devices trains on meshes of 2, 4 and 8 of them."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=8", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, str(SCRIPT)], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["local_devices"] == 8 and [m["devices"] for m in res["meshes"]] == [2, 4, 8]
    for m in res["meshes"]:
        n = m["devices"]
        assert m["max_param_diff"] < 1e-5, m
        # Each device holds 1/n of the batch of 8.
        assert len(m["shards"]) == n and all(s[0] == 8 // n for s in m["shards"]), m
