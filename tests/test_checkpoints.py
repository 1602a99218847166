"""The checkpoints in checkpoints/ load on the CPU although they were saved on a GPU."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.a1 import constants as c
from rl2ac_jax import checkpoint_io
from rl2ac_jax import policy as rl2ac_policy

GPU_SAVED = pathlib.Path(__file__).resolve().parent / "fixtures" / "gpu_saved_730"


def test_gpu_saved_checkpoint_restores_here_and_acts():
    meta = checkpoint_io.read_meta(GPU_SAVED)
    assert "gpu" in meta["device"]  # saved on the GPU machine (orbax records cuda:0)
    policy = rl2ac_policy.load_policy(GPU_SAVED)
    np.testing.assert_allclose(np.asarray(policy.q_default), c.Q_DEFAULT, rtol=1e-6)
    x = jnp.linspace(-1.0, 1.0, 45)
    obs = {"state": jnp.stack([jnp.zeros(45), x]), "history": jnp.stack([jnp.zeros(225), jnp.tile(x, 5)])}
    out = jax.jit(rl2ac_policy.act)(policy, obs)
    assert out.action.shape == (2, 12) and out.q_ref.shape == (2, 12)
    # What this checkpoint answers (computed once on the CPU; deterministic: the latent's mean).
    np.testing.assert_allclose(np.asarray(out.action), REFERENCE_ACTION, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(out.q_r), REFERENCE_Q_R, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(out.q_ref), REFERENCE_Q_R + c.Q_DEFAULT, atol=1e-5)


# act(GPU_SAVED policy) for obs = zeros and obs = linspace(-1, 1, 45) (history: it, 5 times).
REFERENCE_ACTION = np.array([
    [-0.4265993, -0.2002998, 0.1972803, -2.1023529, 1.2652185, 1.3936721, -0.1830162, -0.0765443,
     0.1162167, 0.3137046, 0.651067, 1.6534429],
    [-4.7062044, 0.5965918, 0.8097727, -1.3946881, -1.9152406, -1.4994887, -0.9126265, -1.927474,
     -4.1368136, -2.692646, -2.4726238, 0.6654947],
])
REFERENCE_Q_R = np.array([
    [-0.0563557, -0.2247371, -0.069533, -0.1214354, 0.0112609, -0.1511006, 0.1556506, -0.1751399,
     -0.16302, 0.0731246, -0.1011193, -0.033744],
    [-0.2519063, -0.6027028, -0.4475388, -0.2295871, -0.1049221, -0.1519837, -0.1245725, -0.1380845,
     -0.2365472, -0.069542, 0.1022197, 0.0677108],
])


CHECKPOINTS = pathlib.Path(__file__).resolve().parent.parent / "checkpoints"
# every shipped policy: flat (CPU, H100) and rough terrain (CPU chain, H100); rough ones add issue 12's checks
SHIPPED_ALL = ("rl2ac_a1", "rl2ac_a1_h100", "rl2ac_a1_rough", "rl2ac_a1_rough_h100")


def test_every_shipped_policy_folder_is_tested():
    shipped = {p.parent.name for p in CHECKPOINTS.glob("*/policy.json")}
    assert shipped == set(SHIPPED_ALL), f"add {sorted(shipped - set(SHIPPED_ALL))} to SHIPPED_ALL"


@pytest.mark.parametrize("name", SHIPPED_ALL)
def test_shipped_policy_loads_acts_and_its_policy_json_is_its_own_walk(name):
    """checkpoints/NAME (train.ship): the policy loads on the CPU and acts; the criteria in
    policy.json are those its walk figures give (train.ship.check_criteria), nothing hand-set;
    a rough-terrain policy's terrain checks are those its terrain_walk figures give, and pass."""
    import json

    from eval import terrain_walk
    from train import ship

    folder = CHECKPOINTS / name
    record = json.loads((folder / "policy.json").read_text())
    meta = checkpoint_io.read_meta(checkpoint_io.find_checkpoint(folder))
    if "rough" in name:
        results = record["terrain_walk"]["results"]
        assert record["terrain_checks"] == terrain_walk.checks(results)
        assert not record["terrain_checks_missing"] and all(record["terrain_checks"].values())
        assert all(results[cond]["n"] >= 256 for cond, *_ in terrain_walk.CHECKS)
    assert record["iteration"] == meta["iteration"] and record["env_steps"] == meta["env_steps"]
    results = record["walk"]["results"]
    assert {k: v["pass"] for k, v in ship.check_criteria(results).items()} == {
        k: v["pass"] for k, v in record["criteria"].items()}
    assert record["walks"] == (not record["criteria_missing"] and all(v["pass"] for v in record["criteria"].values()))
    assert results["vx05"]["n"] >= 256 and results["vx05"]["seconds"] >= 10.0
    assert results["vx05"]["vx"] >= 0.45 and results["vx05"]["fall_rate"] <= 0.02  # it walks forward
    policy = rl2ac_policy.load_policy(folder)
    np.testing.assert_allclose(np.asarray(policy.q_default), c.Q_DEFAULT, rtol=1e-6)
    obs = {"state": jnp.zeros((3, 45)), "history": jnp.zeros((3, 225))}
    out = jax.jit(rl2ac_policy.act)(policy, obs)
    assert out.action.shape == (3, 12) and bool(jnp.all(jnp.isfinite(out.action)))
    assert bool(jnp.all(jnp.isfinite(out.q_ref))) and out.v_hat.shape == (3, 3)
