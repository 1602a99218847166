"""The checkpoints in checkpoints/ load on the CPU although they were saved on a GPU."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.a1 import constants as c
from rl2ac_jax import checkpoint_io
from rl2ac_jax import policy as rl2ac_policy

CHECKPOINTS = pathlib.Path(__file__).resolve().parent.parent / "checkpoints"
# The paper-scale run's first snapshot (25M env steps), written on an H200.
GPU_SAVED = CHECKPOINTS / "scale" / "0025067520"
PAPER_STATE = CHECKPOINTS / "train_state" / "rl2ac_a1_paper"  # that run's full state, also GPU-saved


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
    [-0.025475, -0.1929195, 0.0017445, -0.0703739, 0.0051316, -0.1658748, 0.1476582, -0.0565495,
     -0.101204, -0.086454, 0.0238485, -0.0759613],
    [-0.4336059, 0.1598385, -0.2472813, -0.1957449, -1.1526649, -0.1143386, 0.4298644, 0.28163,
     -0.3560281, -0.5421498, -0.5817375, -0.0984217],
])
REFERENCE_Q_R = np.array([
    [0.0147818, 0.0768157, -0.0178946, -0.0026774, -0.0247412, -0.0177101, 0.1345226, -0.0385365,
     -0.0433826, 0.0184518, -0.0406717, 0.0097793],
    [-0.6721535, -0.4406655, -0.1848582, -0.3385503, -0.24435, -0.1035284, -0.1900719, 0.1460643,
     -0.4669964, 0.0834486, 0.1242831, -0.2419819],
])


def test_the_gpu_saved_full_train_state_restores_here():
    """The paper-scale run's one full state (resumed by the next link, possibly on a fresh
    machine): parameters, Adam state, normaliser and key restore on the CPU, and it is at least
    as far as the newest snapshot."""
    tree, meta = checkpoint_io.restore(PAPER_STATE)
    assert {"params", "opt_state", "normalizer", "key"} <= set(tree)
    assert {"cenet", "actor", "critic"} <= set(tree["params"])
    assert "gpu" in meta["device"]
    newest = max(int(p.name) for p in (CHECKPOINTS / "scale").iterdir())
    assert meta["env_steps"] >= newest
    assert meta["config"]["num_timesteps"] == 576_000_000  # the paper's budget


# every shipped policy: flat (576M; 12.3M on a CPU) and rough terrain (199.5M); rough ones add the terrain checks
SHIPPED_ALL = ("rl2ac_a1", "rl2ac_a1_cpu12m", "rl2ac_a1_rough")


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
