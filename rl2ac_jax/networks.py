"""Actor π(a_t | o_t, v̂_t, z_t) and critic V(o_t, v_t, d_t, h_t) of the paper (Sec. V-A, Fig. 5).

    actor   [o_t (45), v̂_t (3), z_t (16)] [64] ─(512, 256, 128) ELU─► mean of a_t [12]
            with a state-independent learned log-std (init std 0.5; legged_gym's 1.0 leaves
            about 1% of the first steps with a reward above the only_positive clip);
            the mean's output layer starts at 0.01 x LeCun-normal, so the first actions are
            q_default + noise (Andrychowicz et al. 2021, "What matters in on-policy RL", and
            brax / purejaxrl's small policy heads; studies/init_policy.py measures why)
    critic  [o_t (45), privileged (P)]     ─(512, 256, 128) ELU─► V [scalar]

The critic's privileged input is the env's obs["privileged"]: true v_t (3), the disturbance
force d_t (3) and the height scan h_t (P - 6). The action distribution is a plain Normal (no
tanh squashing; the env clips the raw action), brax's distribution.NormalDistribution.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from brax.training import distribution

from rl2ac_jax.cenet import MLP, check_positive_sizes


@dataclasses.dataclass(frozen=True)
class ActorCriticConfig:
    """Hidden sizes (DreamWaQ / legged_gym A1) and the initial action std."""

    actor_hidden: tuple[int, ...] = (512, 256, 128)
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    # Initial action std. legged_gym's 1.0 makes the noise's own penalties exceed the tracking
    # terms on ~99% of steps, so the clipped reward is ~0 and PPO has no signal; 0.5: 55%
    # (studies/init_policy.py, RESULTS.md).
    init_std: float = 0.5
    # Scale of the actor's output-layer init (1: flax's LeCun normal). At 1 the initial mean is a
    # random function of o_t and of the sampled latent z_t: rms 0.43, changing by 0.57 per step.
    init_output_scale: float = 0.01

    def __post_init__(self):
        check_positive_sizes(
            "networks", actor_hidden=self.actor_hidden, critic_hidden=self.critic_hidden
        )
        if not self.init_std > 0:
            raise ValueError(f"networks.init_std must be positive, got {self.init_std!r}")
        if not self.init_output_scale > 0:
            raise ValueError(
                f"networks.init_output_scale must be positive, got {self.init_output_scale!r}"
            )


class Actor(nn.Module):
    """π(a_t | o_t, v̂_t, z_t): a Normal with a state-dependent mean and a learned std."""

    hidden: tuple[int, ...]
    action_size: int = 12
    init_std: float = 1.0
    init_output_scale: float = 1.0
    dtype: Any = None  # the MLP's compute dtype (None: float32); log_std stays float32

    @nn.compact
    def __call__(
        self, obs: jax.Array, v_hat: jax.Array, z: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        """o_t [..., 45], v̂_t [..., 3], z_t [..., 16] -> (loc [..., 12], scale [..., 12])."""
        loc = MLP(self.hidden, self.action_size, self.init_output_scale, dtype=self.dtype)(
            jnp.concatenate([obs, v_hat, z], axis=-1)
        )
        log_std = self.param(
            "log_std", nn.initializers.constant(math.log(self.init_std)), (self.action_size,)
        )
        return loc, jnp.broadcast_to(jnp.exp(log_std), loc.shape)


class Critic(nn.Module):
    """V(o_t, v_t, d_t, h_t)."""

    hidden: tuple[int, ...]
    dtype: Any = None  # the MLP's compute dtype (None: float32)

    @nn.compact
    def __call__(self, obs: jax.Array, privileged: jax.Array) -> jax.Array:
        """o_t [..., 45], privileged [..., P] -> V [...]."""
        x = jnp.concatenate([obs, privileged], axis=-1)
        return jnp.squeeze(MLP(self.hidden, 1, dtype=self.dtype)(x), axis=-1)


def make_actor(config: ActorCriticConfig, action_size: int = 12, dtype: Any = None) -> Actor:
    """dtype: compute dtype in training (None: float32; a deployed policy is always float32)."""
    return Actor(hidden=config.actor_hidden, action_size=action_size, init_std=config.init_std,
                 init_output_scale=config.init_output_scale, dtype=dtype)


def make_critic(config: ActorCriticConfig, dtype: Any = None) -> Critic:
    return Critic(hidden=config.critic_hidden, dtype=dtype)


def action_distribution(action_size: int = 12) -> distribution.NormalDistribution:
    """The non-squashed Normal over a_t [..., action_size]; parameters are (loc, scale)."""
    return distribution.NormalDistribution(event_size=action_size)
