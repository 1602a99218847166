"""CENet: DreamWaQ's context-aided estimator network, extended with q_r (Sec. V-A, Eq. 6).

A β-VAE over the observation history o_t^H:

        encoder  o_t^H [225] ─(128, 64) ELU─► μ_z [16], log σ²_z [16], v̂_t [3], q_r [12]
        z_t = μ_z + σ_z · ε,  ε ~ N(0, I)                      (reparameterisation)
        decoder  [z_t, v̂_t] [19] ─(64, 128) ELU─► ô_{t+1} [45]

q_r estimates the next joint positions q_{t+1}, in the env's convention q_{t+1} - q_default; the
controller's reference is q_ref = q_r + q_default. The loss is Eq. (6):

        L_CE  = L_est + L_VAE
        L_est = MSE(v̂_t, v_t) + MSE(q_r, q_{t+1})
        L_VAE = MSE(ô_{t+1}, o_{t+1}) + β · KL(N(μ_z, σ_z²) ‖ N(0, I))

o_{t+1} is the normalised observation (the trainer's running statistics), so each of its 45
entries has unit variance; MSE is the mean over them and KL the sum over the 16 latents.

Targets built from the next observation (q_{t+1}, o_{t+1}) are masked per sample: on a step
that ends an episode, brax's auto-reset replaces the next observation with a post-reset one.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct


def check_positive_sizes(owner: str, **sizes: int | Sequence[int]) -> None:
    """Raises ValueError naming the first non-positive size."""
    for name, value in sizes.items():
        values = value if isinstance(value, (tuple, list)) else (value,)
        if not values or any(int(v) <= 0 for v in values):
            raise ValueError(f"{owner}.{name} must be positive, got {value!r}")


@dataclasses.dataclass(frozen=True)
class CENetConfig:
    """CENet sizes (DreamWaQ; paper Sec. V-A) and the β of its β-VAE loss.

    β: neither the RL2AC paper nor DreamWaQ states a value. With MSE the mean over o_{t+1}'s 45
    normalised entries, β = 1/45 ≈ 0.02 is the plain VAE (unit-variance Gaussian decoder,
    ELBO per entry). β = 1 on raw (unnormalised) targets, as before, weighed the KL ~100x above
    the reconstruction: the latent collapsed (KL 2e-5 nats, σ_z = 1), so the actor got noise.
    """

    encoder_hidden: tuple[int, ...] = (128, 64)
    decoder_hidden: tuple[int, ...] = (64, 128)
    latent_size: int = 16  # z_t
    velocity_size: int = 3  # v̂_t, body-frame linear velocity
    q_size: int = 12  # q_r, one per joint
    beta: float = 0.02

    def __post_init__(self):
        check_positive_sizes(
                "cenet",
                encoder_hidden=self.encoder_hidden,
                decoder_hidden=self.decoder_hidden,
                latent_size=self.latent_size,
                velocity_size=self.velocity_size,
                q_size=self.q_size,
        )
        if self.beta < 0:
            raise ValueError(f"cenet.beta must be >= 0, got {self.beta!r}")


@struct.dataclass
class CENetOutput:
    """Encoder outputs and the decoder's reconstruction; leading batch axes [...] are free."""

    z: jax.Array  # [..., 16] reparameterised sample μ + σ·ε
    z_mean: jax.Array  # [..., 16] μ_z
    z_log_var: jax.Array  # [..., 16] log σ_z²
    v_hat: jax.Array  # [..., 3] v̂_t
    q_r: jax.Array  # [..., 12] estimate of q_{t+1} - q_default
    obs_next_hat: jax.Array  # [..., 45] ô_{t+1}


@struct.dataclass
class CENetTargets:
    """Supervision for Eq. (6); leading batch axes [B] (or [T, B])."""

    velocity: jax.Array  # [B, 3] true v_t (obs["velocity"])
    q_next: jax.Array  # [B, 12] true q_{t+1} - q_default (next_obs["q"])
    obs_next: jax.Array  # [B, 45] o_{t+1} (next_obs["state"])


class MLP(nn.Module):
    """Dense layers with ELU between them, a linear output layer.

    out_scale: the output layer's initial weights are LeCun-normal times this (1: flax's
    default). A policy head starts near 0 with 0.01 (networks.ActorCriticConfig).
    dtype: the hidden layers' compute dtype (None: that of the parameters, float32; jnp.bfloat16
    for mixed precision in training, train/config.py PPOConfig.network_dtype). Parameters stay
    float32, and with a dtype set the output layer computes in float32.
    """

    hidden: Sequence[int]
    out_size: int
    out_scale: float = 1.0
    dtype: Any = None

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.elu(nn.Dense(width, dtype=self.dtype)(x))
        init = nn.initializers.variance_scaling(self.out_scale**2, "fan_in", "truncated_normal")
        # the output layer in float32 whenever the hidden ones are not: V, the action mean and the
        # CENet's heads feed GAE, the PPO ratio and the losses, where bfloat16's 8 bits would round
        out_dtype = None if self.dtype is None else jnp.float32
        return nn.Dense(self.out_size, kernel_init=init, dtype=out_dtype)(x)


class CENet(nn.Module):
    """φ_e(o_t^H) of the paper, with the β-VAE decoder used only in training.

    Attributes:
        config: sizes.
        obs_size: size of one observation o_t (the decoder's output), 45 for the A1.
        dtype: the MLPs' compute dtype (None: float32).
    """

    config: CENetConfig
    obs_size: int = 45
    dtype: Any = None  # compute dtype of the MLPs (MLP.dtype)

    def setup(self):
        c = self.config
        self.encoder = MLP(c.encoder_hidden, 2 * c.latent_size + c.velocity_size + c.q_size, dtype=self.dtype)
        self.decoder = MLP(c.decoder_hidden, self.obs_size, dtype=self.dtype)

    def encode(self, history: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """o_t^H [..., 225] -> μ_z [..., 16], log σ_z² [..., 16], v̂ [..., 3], q_r [..., 12]."""
        c = self.config
        out = self.encoder(history)
        splits = (c.latent_size, 2 * c.latent_size, 2 * c.latent_size + c.velocity_size)
        z_mean, z_log_var, v_hat, q_r = jnp.split(out, splits, axis=-1)
        return z_mean, z_log_var, v_hat, q_r

    def decode(self, z: jax.Array, v_hat: jax.Array) -> jax.Array:
        """[z [..., 16], v̂ [..., 3]] -> ô_{t+1} [..., 45]."""
        return self.decoder(jnp.concatenate([z, v_hat], axis=-1))

    def __call__(self, history: jax.Array, noise: jax.Array) -> CENetOutput:
        """o_t^H [..., 225], ε [..., 16] -> CENetOutput; ε = 0 gives z = μ_z."""
        z_mean, z_log_var, v_hat, q_r = self.encode(history)
        z = reparameterize(z_mean, z_log_var, noise)
        return CENetOutput(
                z=z,
                z_mean=z_mean,
                z_log_var=z_log_var,
                v_hat=v_hat,
                q_r=q_r,
                obs_next_hat=self.decode(z, v_hat),
        )


def reparameterize(z_mean: jax.Array, z_log_var: jax.Array, noise: jax.Array) -> jax.Array:
    """z = μ + exp(½ log σ²) · ε, all [..., 16]."""
    return z_mean + jnp.exp(0.5 * z_log_var) * noise


def _masked_mean(per_sample: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean of per_sample [B] over samples with mask 1; 0 when every sample is masked."""
    return jnp.sum(per_sample * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def cenet_loss_terms(
        out: CENetOutput, targets: CENetTargets, mask: jax.Array, beta: float
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """L_CE of Eq. (6) from CENet outputs; returns (loss, terms).

    Args:
        out: CENet outputs, batch axes [B].
        targets: supervision, batch axes [B].
        mask: [B], 1 where the next-observation targets (q_{t+1}, o_{t+1}) are valid (not done).
        beta: the β-VAE weight of the KL term.
    """
    mask = mask.astype(out.q_r.dtype)
    velocity = jnp.mean(jnp.square(out.v_hat - targets.velocity))
    q_next = _masked_mean(jnp.mean(jnp.square(out.q_r - targets.q_next), axis=-1), mask)
    recon = _masked_mean(jnp.mean(jnp.square(out.obs_next_hat - targets.obs_next), axis=-1), mask)
    # KL(N(μ, σ²) ‖ N(0, I)), summed over the latent, averaged over the batch.
    kl = jnp.mean(
            0.5
            * jnp.sum(
                    jnp.square(out.z_mean) + jnp.exp(out.z_log_var) - 1.0 - out.z_log_var, axis=-1
            )
    )
    loss = velocity + q_next + recon + beta * kl
    # How much of v_t's variance v̂ explains (1 - MSE / var), over the batch.
    var = jnp.mean(jnp.var(targets.velocity, axis=0))
    terms = {"velocity": velocity, "q_next": q_next, "recon": recon, "kl": kl,
             "kl_per_dim": kl / out.z_mean.shape[-1],
             "velocity_r2": 1.0 - velocity / jnp.maximum(var, 1e-8),
             "sigma_z": jnp.mean(jnp.exp(0.5 * out.z_log_var))}
    return loss, terms


def cenet_loss(
        cenet: CENet,
        params,
        history: jax.Array,
        noise: jax.Array,
        targets: CENetTargets,
        mask: jax.Array,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """L_CE of Eq. (6) as a function of the CENet params (differentiate with jax.grad).

    Args:
        cenet: the module.
        params: its variables ({"params": ...}).
        history: o_t^H [B, 225] (normalised, as the policy sees it).
        noise: ε [B, 16].
        targets: supervision [B, ...].
        mask: [B], 1 where the next-observation targets are valid.
    """
    out = cenet.apply(params, history, noise)
    return cenet_loss_terms(out, targets, mask, cenet.config.beta)
