"""The networks, the optimiser and the training state they are trained in."""

from __future__ import annotations

from typing import Any, Mapping, NamedTuple

import jax
import jax.numpy as jnp
import optax
from brax.training import distribution
from brax.training.acme import running_statistics
from flax import struct

from rl2ac_jax.cenet import CENet
from rl2ac_jax.networks import Actor, Critic, action_distribution, make_actor, make_critic
from train.config import ConfigError, PPOConfig, TrainConfig

# Observation entries fed to the networks, hence normalised; "velocity" and "q" are targets.
NORMALIZED_KEYS = ("state", "history", "privileged")
REQUIRED_KEYS = NORMALIZED_KEYS + ("velocity", "q")
# std = sqrt(var + STD_EPS) >= 0.1: an input that barely varied early is not blown up later.
STD_EPS = 1e-2


class Networks(NamedTuple):
    """The modules (static; their variables live in Params)."""

    cenet: CENet
    actor: Actor
    critic: Critic
    action_dist: distribution.NormalDistribution


@struct.dataclass
class Params:
    """Flax variables ({"params": ...}) of each network."""

    cenet: Any
    actor: Any
    critic: Any


@struct.dataclass
class TrainingState:
    """Everything the jitted iteration carries; all of it is checkpointed."""

    params: Params
    opt_state: optax.OptState  # Adam moments, step count and (adaptive) learning rate
    normalizer: running_statistics.RunningStatisticsState  # over NORMALIZED_KEYS
    key: jax.Array  # [2] uint32 PRNG key


def _feature_size(observation_size: Mapping[str, Any], key: str) -> int:
    shape = observation_size[key]
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    if len(shape) != 1:
        raise ConfigError(f"observation {key!r} must be a vector, got shape {shape}")
    return shape[0]


def check_observation_size(config: TrainConfig, observation_size: Any) -> dict[str, int]:
    """Checks the env's observation dict against the contract; returns {key: size}."""
    if not isinstance(observation_size, Mapping):
        raise ConfigError("env observations must be a dict with keys " + ", ".join(REQUIRED_KEYS))
    missing = [k for k in REQUIRED_KEYS if k not in observation_size]
    if missing:
        raise ConfigError(f"env observations lack {', '.join(missing)}")
    sizes = {k: _feature_size(observation_size, k) for k in REQUIRED_KEYS}
    expected = {"velocity": config.cenet.velocity_size, "q": config.cenet.q_size}
    for key, size in expected.items():
        if sizes[key] != size:
            raise ConfigError(
                f"env observation {key!r} has size {sizes[key]}, CENet expects {size}"
            )
    return sizes


def make_networks(config: TrainConfig, sizes: Mapping[str, int], action_size: int) -> Networks:
    """The trained networks; ppo.network_dtype "bfloat16" computes their layers in bfloat16
    (parameters, losses and the physics stay float32)."""
    dtype = jnp.bfloat16 if config.ppo.network_dtype == "bfloat16" else None
    return Networks(
        cenet=CENet(config.cenet, obs_size=sizes["state"], dtype=dtype),
        actor=make_actor(config.networks, action_size, dtype),
        critic=make_critic(config.networks, dtype),
        action_dist=action_distribution(action_size),
    )


def make_optimizer(ppo: PPOConfig) -> optax.GradientTransformation:
    """Adam behind a global-norm clip; the learning rate is a state entry the schedule sets."""

    def chain(learning_rate):
        return optax.chain(optax.clip_by_global_norm(ppo.max_grad_norm), optax.adam(learning_rate))

    return optax.inject_hyperparams(chain)(learning_rate=ppo.learning_rate)


def init_training_state(
    networks: Networks,
    optimizer: optax.GradientTransformation,
    sizes: Mapping[str, int],
    key: jax.Array,
) -> TrainingState:
    """Fresh parameters, optimiser state and normaliser; `key` seeds them and the run."""
    key, k_cenet, k_actor, k_critic = jax.random.split(key, 4)
    zeros = {k: jnp.zeros((sizes[k],)) for k in NORMALIZED_KEYS}
    latent = jnp.zeros((networks.cenet.config.latent_size,))
    velocity = jnp.zeros((networks.cenet.config.velocity_size,))
    params = Params(
        cenet=networks.cenet.init(k_cenet, zeros["history"], latent),
        actor=networks.actor.init(k_actor, zeros["state"], velocity, latent),
        critic=networks.critic.init(k_critic, zeros["state"], zeros["privileged"]),
    )
    return TrainingState(
        params=params,
        opt_state=optimizer.init(params),
        # std_eps as an f32 array, as it comes out of the jitted update (exact checkpoints).
        normalizer=running_statistics.init_state(zeros, std_eps=jnp.float32(STD_EPS)),
        key=key,
    )
