"""Pytrees that survive any batching: Params validates where a user builds it, not
where JAX rebuilds it from leaves (jit, vmap, pmap-of-vmap give [D, N, ...] leaves)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rl2ac_jax import controller as C


def test_unflatten_takes_leaves_of_any_shape():
    p = C.Params(kappa=1.2, lambda0=3.0, k0=20.0, tau_limit=33.5)
    leaves, tree = jax.tree_util.tree_flatten(p)
    # [2, 3] leaves: gamma0 would be read as a non-square "matrix" if unflatten validated.
    q = jax.tree_util.tree_unflatten(tree, [np.full((2, 3), 0.5) for _ in leaves])
    assert q.gamma0.shape == (2, 3) and q.variant == "diagonal"
    # non-values (axis specs, sentinels) too
    spec = jax.tree_util.tree_unflatten(tree, [None] * len(leaves))
    assert spec.kappa is None


def test_jit_and_nested_vmap_rebuild_params():
    p = C.Params(kappa=1.2, lambda0=3.0, k0=20.0)
    batched = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (2, 3)), p)
    out = jax.jit(jax.vmap(jax.vmap(lambda q: q.replace(kappa=q.kappa * 2))))(batched)
    np.testing.assert_allclose(np.asarray(out.kappa), 2.4, rtol=1e-6)
    assert out.gamma0.shape == (2, 3)


def test_bad_values_still_raise_one_line_errors():
    with pytest.raises(ValueError, match=r"^Params.kappa=-1.0: must be >= 0$"):
        C.Params(kappa=-1.0)
    with pytest.raises(ValueError, match="norm\\(gamma0\\) must be < k0"):
        C.Params(gamma0=30.0, k0=20.0)
    with pytest.raises(ValueError, match="Params.kd"):
        C.Params().replace(kd=0.0)


def test_doubly_vmapped_env_reset():
    from envs.a1.env import A1Env

    env = A1Env(law="rl2ac")
    keys = jax.random.split(jax.random.PRNGKey(0), 6).reshape(2, 3, 2)  # [D, N, 2]
    state = jax.jit(jax.vmap(jax.vmap(env.reset)))(keys)
    assert state.info["ctrl_params"].gamma0.shape == (2, 3)
    assert state.pipeline_state.qpos.shape == (2, 3, 19)
    assert np.all(np.isfinite(np.asarray(state.obs["state"])))


def test_replace_unchecked_skips_validation_but_not_field_names():
    """Batched [B] settings are not one robot's: replace_unchecked keeps them without the class's
    checks (a [B] gamma0 read as per-joint would fail norm(gamma0) < k0 against another robot's k0)."""
    import jax.numpy as jnp

    from rl2ac_jax import controller as C
    from rl2ac_jax import pytree_params

    base = C.Params()
    with pytest.raises(ValueError, match="gamma0"):
        base.replace(gamma0=jnp.array([6.0, 1.0]), k0=jnp.array([30.0, 5.0]))
    p = pytree_params.replace_unchecked(base, gamma0=jnp.array([6.0, 1.0]), k0=jnp.array([30.0, 5.0]))
    assert p.gamma0.shape == (2,) and p.kappa == base.kappa and p.variant == base.variant
    with pytest.raises(ValueError, match="unknown Params fields"):
        pytree_params.replace_unchecked(base, gain=1.0)
