"""Two virtual CPU devices: sweeps and training split their batch and match one device."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np

SCRIPT = pathlib.Path(__file__).parent / "multidevice" / "check_two_devices.py"


def test_two_devices_match_one_and_really_shard(sweep_policy):
    # two devices, and the rest of the suite's XLA flags (conftest.py: LLVM at -O1)
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "device_count" not in f)
    env = dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count=2".strip(), JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, str(SCRIPT)], env=env, capture_output=True, text=True, timeout=900,
                          cwd=pathlib.Path(__file__).parent.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2
    assert out["sweep_sharded_devices"] == 2 and out["train_params_devices"] == 2
    # the same sweep on this process's one device (robot i is the same robot in any chunk size)
    from envs.a1 import disturbance as D
    from eval import sweeps

    groups = sweeps.run([sweeps.Condition("load", D.payload(5.0))], sweep_policy, num_robots=2, seconds=0.1,
                        warmup=0.02, shard=False, progress=False)
    one = {g.mode: g.per_robot["mean_vx"] for g in groups}
    assert set(one) == set(out["sweep_mean_vx"]) and all(np.any(v != 0) for v in one.values())
    # MJX contacts amplify the partitioned program's different float rounding a little.
    diff = max(float(np.max(np.abs(one[m] - np.asarray(out["sweep_mean_vx"][m])))) for m in one)
    assert diff < 2e-3, (diff, out)
    assert out["train_max_diff"] < 1e-4, out
    assert out["walk_check_compiles"] == 0, out  # the background executable fits the replicated state
    assert out["iteration_compiles"] == 0, out  # and the iteration's fits the replicated state and split envs
    assert out["slot_field_devices"] == 2 and out["slot_field_split"], out  # per-slot fields split as the envs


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
