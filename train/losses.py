"""The joint loss of one minibatch: PPO (clipped surrogate, value, entropy) + L_CE (Eq. 6)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from rl2ac_jax import policy as rl2ac_policy
from rl2ac_jax.cenet import CENetTargets, cenet_loss_terms
from train.config import PPOConfig
from train.state import Networks, Params


@struct.dataclass
class Batch:
    """Flat samples of a rollout, [N, ...] (N = T x B, or a minibatch of it)."""

    state: jax.Array  # [N, 45] normalised o_t
    history: jax.Array  # [N, 225] normalised o_t^H
    privileged: jax.Array  # [N, P] normalised critic extras
    targets: CENetTargets  # raw v_t, q_{t+1}, o_{t+1}
    mask: jax.Array  # [N] 1 - done: next-observation targets valid
    action: jax.Array  # [N, 12] sampled a_t
    log_prob: jax.Array  # [N] log π_old(a_t)
    loc: jax.Array  # [N, 12] π_old's mean
    scale: jax.Array  # [N, 12] π_old's std
    latent_noise: jax.Array  # [N, 16] ε used for z at collection
    advantage: jax.Array  # [N]
    returns: jax.Array  # [N] value targets
    value: jax.Array  # [N] V_old(o_t)


def loss(
    params: Params, batch: Batch, networks: Networks, ppo: PPOConfig
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """L = L_clip + c_v L_V - c_e H + c_ce L_CE on one minibatch; returns (L, metrics)."""
    actor_noise = batch.latent_noise if ppo.sample_latent else jnp.zeros_like(batch.latent_noise)
    (loc, scale), out = rl2ac_policy.forward(
        networks.cenet,
        networks.actor,
        params.cenet,
        params.actor,
        batch.state,
        batch.history,
        actor_noise,
        batch.targets.velocity if ppo.oracle_velocity else None,
    )
    if not ppo.sample_latent:  # the β-VAE still needs a sampled z
        out = networks.cenet.apply(params.cenet, batch.history, batch.latent_noise)

    # Clipped surrogate (PPO).
    log_prob = networks.action_dist.log_prob((loc, scale), batch.action)
    ratio = jnp.exp(log_prob - batch.log_prob)
    clipped = jnp.clip(ratio, 1.0 - ppo.clip_epsilon, 1.0 + ppo.clip_epsilon)
    policy_loss = -jnp.mean(jnp.minimum(ratio * batch.advantage, clipped * batch.advantage))

    # Value loss, clipped around the collection-time value (rsl_rl).
    value = networks.critic.apply(params.critic, batch.state, batch.privileged)
    value_loss = jnp.square(value - batch.returns)
    if ppo.clip_value_loss:
        value_clipped = batch.value + jnp.clip(
            value - batch.value, -ppo.clip_epsilon, ppo.clip_epsilon
        )
        value_loss = jnp.maximum(value_loss, jnp.square(value_clipped - batch.returns))
    value_loss = jnp.mean(value_loss)

    dist = networks.action_dist.create_dist((loc, scale))
    entropy = jnp.mean(jnp.sum(dist.entropy(), axis=-1))
    # KL(π_old ‖ π), for the adaptive learning rate only.
    kl = jnp.mean(dist.kl_divergence(networks.action_dist.create_dist((batch.loc, batch.scale))))

    cenet_loss, cenet_terms = cenet_loss_terms(
        out, batch.targets, batch.mask, networks.cenet.config.beta
    )
    total = (
        policy_loss
        + ppo.value_loss_coef * value_loss
        - ppo.entropy_coef * entropy
        + ppo.cenet_loss_coef * cenet_loss
    )
    metrics = {
        "loss/total": total,
        "loss/policy": policy_loss,
        "loss/value": value_loss,
        "loss/entropy": entropy,
        "loss/cenet": cenet_loss,
        **{f"cenet/{k}": v for k, v in cenet_terms.items()},
        "ppo/approx_kl": jax.lax.stop_gradient(kl),
        "ppo/clip_fraction": jnp.mean(jnp.abs(ratio - 1.0) > ppo.clip_epsilon),
        "ppo/action_std": jnp.mean(scale),
    }
    return total, metrics
