"""CENet (Eq. 6) and the actor/critic networks: shapes, the loss, its mask."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from rl2ac_jax.cenet import (
    CENet,
    CENetConfig,
    CENetTargets,
    cenet_loss,
    cenet_loss_terms,
    reparameterize,
)
from rl2ac_jax.networks import (
    ActorCriticConfig,
    action_distribution,
    make_actor,
    make_critic,
)

B = 8
HISTORY, OBS, LATENT = 225, 45, 16


@pytest.fixture(scope="module")
def cenet():
    return CENet(CENetConfig(), obs_size=OBS)


@pytest.fixture(scope="module")
def batch():
    k = jax.random.split(jax.random.PRNGKey(0), 5)
    history = jax.random.normal(k[0], (B, HISTORY))
    # Learnable targets: fixed linear maps of the history.
    targets = CENetTargets(
        velocity=history[:, :3] * 0.5,
        q_next=history[:, 9:21] + 0.1,
        obs_next=history[:, :OBS] * 0.8,
    )
    noise = jax.random.normal(k[1], (B, LATENT))
    mask = jnp.array([1, 1, 0, 1, 0, 1, 1, 1], jnp.float32)
    return history, noise, targets, mask


@pytest.fixture(scope="module")
def params(cenet, batch):
    history, noise, _, _ = batch
    return cenet.init(jax.random.PRNGKey(1), history, noise)


@pytest.fixture(scope="module")
def loss_fn(cenet):
    return jax.jit(lambda p, h, n, t, m: cenet_loss(cenet, p, h, n, t, m))


def test_cenet_output_shapes(cenet, params, batch):
    history, noise, _, _ = batch
    out = cenet.apply(params, history, noise)
    assert out.z.shape == out.z_mean.shape == out.z_log_var.shape == (B, LATENT)
    assert out.v_hat.shape == (B, 3)
    assert out.q_r.shape == (B, 12)
    assert out.obs_next_hat.shape == (B, OBS)
    single = cenet.apply(params, history[0], noise[0])  # no batch axis
    np.testing.assert_allclose(single.q_r, out.q_r[0], rtol=1e-5, atol=1e-6)


def test_encoder_layer_sizes_follow_config(params):
    enc = params["params"]["encoder"]
    # (128, 64) hidden, then 16 + 16 + 3 + 12 = 47 outputs.
    assert [enc[f"Dense_{i}"]["kernel"].shape for i in range(3)] == [
        (HISTORY, 128), (128, 64), (64, 47)
    ]
    dec = params["params"]["decoder"]
    assert [dec[f"Dense_{i}"]["kernel"].shape for i in range(3)] == [
        (LATENT + 3, 64), (64, 128), (128, OBS)
    ]


def test_zero_noise_gives_the_mean(cenet, params, batch):
    history, noise, _, _ = batch
    out = cenet.apply(params, history, jnp.zeros_like(noise))
    np.testing.assert_array_equal(out.z, out.z_mean)
    np.testing.assert_allclose(
        reparameterize(jnp.ones(2), jnp.log(jnp.full(2, 4.0)), jnp.array([1.0, -0.5])),
        [3.0, 0.0],  # 1 + 2·1, 1 + 2·(-0.5)
        rtol=1e-6,
    )


def test_loss_decreases_with_adam(loss_fn, params, batch):
    history, noise, targets, mask = batch
    optimizer = optax.adam(1e-3)
    grad_fn = jax.jit(jax.value_and_grad(lambda p: loss_fn(p, history, noise, targets, mask)[0]))

    p, opt_state = params, optimizer.init(params)
    first = None
    for _ in range(50):
        value, grads = grad_fn(p)
        first = value if first is None else first
        updates, opt_state = optimizer.update(grads, opt_state)
        p = optax.apply_updates(p, updates)
    last = grad_fn(p)[0]
    assert last < 0.5 * first, (first, last)


def test_masked_targets_are_ignored(loss_fn, params, batch):
    history, noise, targets, mask = batch
    base, terms = loss_fn(params, history, noise, targets, mask)
    masked = mask == 0
    changed = targets.replace(
        q_next=jnp.where(masked[:, None], 1e3, targets.q_next),
        obs_next=jnp.where(masked[:, None], -1e3, targets.obs_next),
    )
    again, terms_again = loss_fn(params, history, noise, changed, mask)
    np.testing.assert_array_equal(base, again)
    # v_t is the current velocity: valid on every sample, never masked.
    moved = targets.replace(velocity=jnp.where(masked[:, None], 1e3, targets.velocity))
    assert loss_fn(params, history, noise, moved, mask)[0] > base + 1.0
    assert set(terms) == {
        "velocity", "q_next", "recon", "kl", "kl_per_dim", "velocity_r2", "sigma_z"
    }
    assert terms_again["q_next"] == terms["q_next"]


def test_diagnostic_terms_by_hand(cenet, params, batch):
    """kl_per_dim = kl / 16, velocity_r2 = 1 - MSE / mean var of v_t, sigma_z = mean σ_z."""
    history, noise, targets, mask = batch
    out = cenet.apply(params, history, noise)
    _, terms = cenet_loss(cenet, params, history, noise, targets, mask)
    mean, log_var = np.asarray(out.z_mean, np.float64), np.asarray(out.z_log_var, np.float64)
    kl = np.mean(0.5 * np.sum(mean**2 + np.exp(log_var) - 1.0 - log_var, axis=-1))
    np.testing.assert_allclose(terms["kl"], kl, rtol=1e-5)
    np.testing.assert_allclose(terms["kl_per_dim"], kl / LATENT, rtol=1e-5)
    v_hat, v = np.asarray(out.v_hat, np.float64), np.asarray(targets.velocity, np.float64)
    mse = np.mean((v_hat - v) ** 2)
    np.testing.assert_allclose(terms["velocity"], mse, rtol=1e-5)
    # The variance of each velocity component over the batch, averaged over the 3 components.
    np.testing.assert_allclose(terms["velocity_r2"], 1.0 - mse / np.mean(np.var(v, axis=0)),
                               rtol=1e-5)
    np.testing.assert_allclose(terms["sigma_z"], np.mean(np.exp(0.5 * log_var)), rtol=1e-5)
    # A perfect estimate explains all of v_t's variance; predicting its batch mean explains none.
    batch_mean = jnp.broadcast_to(jnp.mean(targets.velocity, 0), targets.velocity.shape)
    for v_hat, r2 in ((targets.velocity, 1.0), (batch_mean, 0.0)):
        _, t = cenet_loss_terms(out.replace(v_hat=v_hat), targets, mask, 0.02)
        np.testing.assert_allclose(t["velocity_r2"], r2, atol=1e-5)


def test_masked_mean_by_hand(cenet, params, batch):
    history, noise, targets, mask = batch
    out = cenet.apply(params, history, noise)
    per_sample = np.mean((np.asarray(out.q_r) - np.asarray(targets.q_next)) ** 2, axis=-1)
    expected = per_sample[np.asarray(mask) == 1].mean()
    _, terms = cenet_loss(cenet, params, history, noise, targets, mask)
    np.testing.assert_allclose(terms["q_next"], expected, rtol=1e-5)
    _, all_masked = cenet_loss(cenet, params, history, noise, targets, jnp.zeros(B))
    assert all_masked["q_next"] == 0.0 and all_masked["recon"] == 0.0


def test_beta_weights_the_kl(params, batch):
    history, noise, targets, mask = batch
    loss1, terms = cenet_loss(CENet(CENetConfig(beta=1.0)), params, history, noise, targets, mask)
    loss3, _ = cenet_loss(CENet(CENetConfig(beta=3.0)), params, history, noise, targets, mask)
    np.testing.assert_allclose(loss3 - loss1, 2.0 * terms["kl"], rtol=1e-4)
    assert terms["kl"] >= 0.0


@pytest.mark.parametrize(
    "field, value",
    [("latent_size", 0), ("encoder_hidden", (128, 0)), ("decoder_hidden", ()), ("beta", -1.0)],
)
def test_cenet_config_rejects_bad_sizes(field, value):
    with pytest.raises(ValueError, match=field):
        CENetConfig(**{field: value})


def test_actor_critic_shapes():
    config = ActorCriticConfig()
    actor, critic = make_actor(config), make_critic(config)
    obs, v_hat, z, privileged = (jnp.zeros((B, n)) for n in (OBS, 3, LATENT, 23))
    actor_params = actor.init(jax.random.PRNGKey(0), obs, v_hat, z)
    critic_params = critic.init(jax.random.PRNGKey(1), obs, privileged)

    kernels = [actor_params["params"]["MLP_0"][f"Dense_{i}"]["kernel"].shape for i in range(4)]
    assert kernels == [(OBS + 3 + LATENT, 512), (512, 256), (256, 128), (128, 12)]
    loc, scale = actor.apply(actor_params, obs, v_hat, z)
    assert loc.shape == scale.shape == (B, 12)
    np.testing.assert_allclose(scale, ActorCriticConfig().init_std)  # state-independent

    value = critic.apply(critic_params, obs, privileged)
    assert value.shape == (B,)
    kernel0 = critic_params["params"]["MLP_0"]["Dense_0"]["kernel"]
    assert kernel0.shape == (OBS + 23, 512)


def test_action_distribution_is_an_unsquashed_normal():
    dist = action_distribution(12)
    loc, scale = jnp.zeros(12), jnp.full(12, 2.0)
    x = jnp.full(12, 20.0)  # far outside tanh's range: no squashing
    # log N(20; 0, 2) summed over 12 dims.
    expected = 12 * (-0.5 * (20.0 / 2.0) ** 2 - np.log(2.0) - 0.5 * np.log(2 * np.pi))
    np.testing.assert_allclose(dist.log_prob((loc, scale), x), expected, rtol=1e-5)
    assert dist.postprocess(x)[0] == 20.0


def test_network_config_rejects_bad_values():
    with pytest.raises(ValueError, match="actor_hidden"):
        ActorCriticConfig(actor_hidden=(512, -1))
    with pytest.raises(ValueError, match="init_std"):
        dataclasses.replace(ActorCriticConfig(), init_std=0.0)
    with pytest.raises(ValueError, match="init_output_scale"):
        dataclasses.replace(ActorCriticConfig(), init_output_scale=0.0)


def test_a_fresh_actor_acts_near_the_default_pose():
    """init_output_scale 0.01 (the default): the initial mean is ~0 whatever o_t and z_t are;
    at 1 (flax's plain LeCun init) it is a random function of them (studies/init_policy.py)."""
    k_init, k_obs = jax.random.split(jax.random.PRNGKey(3))
    obs, v_hat, z = (jax.random.normal(k, (256, n)) for k, n in
                     zip(jax.random.split(k_obs, 3), (OBS, 3, LATENT)))

    def loc_rms(config):
        actor = make_actor(config)
        params = actor.init(k_init, obs[0], v_hat[0], z[0])
        return float(jnp.sqrt(jnp.mean(actor.apply(params, obs, v_hat, z)[0] ** 2)))

    small, plain = loc_rms(ActorCriticConfig()), loc_rms(ActorCriticConfig(init_output_scale=1.0))
    assert plain > 0.2, plain
    assert small < 0.01 * plain * 1.5, (small, plain)


def test_output_scale_one_is_flax_default_init():
    """The CENet and critic keep flax's Dense init exactly (out_scale 1): same key, same weights."""
    from flax import linen as nn

    from rl2ac_jax.cenet import MLP

    x = jnp.ones((2, 5))
    ours = MLP((8,), 3).init(jax.random.PRNGKey(0), x)["params"]

    class Plain(nn.Module):
        @nn.compact
        def __call__(self, x):
            hidden = nn.elu(nn.Dense(8)(x))
            return nn.Dense(3)(hidden)

    plain = Plain().init(jax.random.PRNGKey(0), x)["params"]
    ours_leaves, plain_leaves = jax.tree_util.tree_leaves(ours), jax.tree_util.tree_leaves(plain)
    assert len(ours_leaves) == len(plain_leaves) == 4  # two Dense layers' kernel and bias: no extra, none missing
    for a, b in zip(ours_leaves, plain_leaves):
        assert a.shape == b.shape
        np.testing.assert_array_equal(a, b)


def test_bfloat16_compute_keeps_float32_parameters_and_outputs_near_float32s():
    """Mixed precision (train/config.py PPOConfig.network_dtype): the same parameters, the layers
    computed in bfloat16, the outputs cast back to float32 and within bfloat16's rounding."""
    config = ActorCriticConfig(init_output_scale=1.0)
    obs, v_hat, z, privileged = (jax.random.normal(jax.random.PRNGKey(n), (B, m)) for n, m in
                                 enumerate((OBS, 3, LATENT, 23)))
    actor32, actor16 = make_actor(config), make_actor(config, dtype=jnp.bfloat16)
    critic32, critic16 = make_critic(config), make_critic(config, dtype=jnp.bfloat16)
    a_params = actor32.init(jax.random.PRNGKey(0), obs, v_hat, z)
    assert jax.tree.structure(a_params) == jax.tree.structure(actor16.init(jax.random.PRNGKey(0), obs, v_hat, z))
    assert all(x.dtype == jnp.float32 for x in jax.tree.leaves(actor16.init(jax.random.PRNGKey(0), obs, v_hat, z)))
    loc32, _ = actor32.apply(a_params, obs, v_hat, z)
    loc16, scale16 = actor16.apply(a_params, obs, v_hat, z)
    assert loc16.dtype == scale16.dtype == jnp.float32
    assert not np.array_equal(loc16, loc32)  # it did compute in bfloat16
    np.testing.assert_allclose(loc16, loc32, atol=0.05 * float(jnp.abs(loc32).max()))
    c_params = critic32.init(jax.random.PRNGKey(1), obs, privileged)
    v16 = critic16.apply(c_params, obs, privileged)
    assert v16.dtype == jnp.float32
    np.testing.assert_allclose(v16, critic32.apply(c_params, obs, privileged), atol=0.05)
    cenet32, cenet16 = CENet(CENetConfig(), obs_size=OBS), CENet(CENetConfig(), obs_size=OBS, dtype=jnp.bfloat16)
    history = jax.random.normal(jax.random.PRNGKey(5), (B, HISTORY))
    e_params = cenet32.init(jax.random.PRNGKey(2), history, jax.random.normal(jax.random.PRNGKey(3), (B, LATENT)))
    out32 = cenet32.apply(e_params, history, method=CENet.encode)
    out16 = cenet16.apply(e_params, history, method=CENet.encode)
    for a, b in zip(out16, out32):
        assert a.dtype == jnp.float32
        np.testing.assert_allclose(a, b, atol=0.05 * float(jnp.abs(b).max()) + 1e-3)
