"""The checkpoints in checkpoints/ load on the CPU although they were saved on a GPU."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from envs.a1 import constants as c
from rl2ac_jax import checkpoint_io
from rl2ac_jax import policy as rl2ac_policy

IN_PROGRESS = pathlib.Path(__file__).resolve().parent.parent / "checkpoints" / "in_progress" / "rl2ac_a1_flat"


def test_gpu_saved_checkpoint_restores_here_and_acts():
    meta = checkpoint_io.read_meta(IN_PROGRESS)
    assert "gpu" in meta["device"]  # saved on the GPU machine (orbax records cuda:0)
    policy = rl2ac_policy.load_policy(IN_PROGRESS)
    np.testing.assert_allclose(np.asarray(policy.q_default), c.Q_DEFAULT, rtol=1e-6)
    obs = {"state": jnp.zeros((3, 45)), "history": jnp.zeros((3, 225))}
    out = jax.jit(rl2ac_policy.act)(policy, obs)
    assert out.action.shape == (3, 12) and out.q_ref.shape == (3, 12)
    assert bool(jnp.all(jnp.isfinite(out.action)))
