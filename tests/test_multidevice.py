"""Two virtual CPU devices: sweeps and training split their batch and match one device."""

import json
import os
import pathlib
import subprocess
import sys

SCRIPT = pathlib.Path(__file__).parent / "multidevice" / "check_two_devices.py"


def test_two_devices_match_one_and_really_shard():
    # two devices, and the rest of the suite's XLA flags (conftest.py: LLVM at -O1)
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "device_count" not in f)
    env = dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count=2".strip(), JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, str(SCRIPT)], env=env, capture_output=True, text=True, timeout=900,
                          cwd=pathlib.Path(__file__).parent.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2
    assert out["sweep_sharded_devices"] == 2 and out["train_params_devices"] == 2
    # MJX contacts amplify the partitioned program's different float rounding a little.
    assert out["sweep_max_diff"] < 2e-3, out
    assert out["train_max_diff"] < 1e-4, out


def test_batch_not_divisible_by_devices_is_a_one_line_error():
    import pytest

    from rl2ac_jax import sharding

    sharding.check_divisible("num_robots", 4)  # one device here: anything divides
    with pytest.raises(ValueError, match="must be divisible"):
        orig = sharding.jax.device_count
        sharding.jax.device_count = lambda: 3
        try:
            sharding.check_divisible("num_robots", 4)
        finally:
            sharding.jax.device_count = orig
