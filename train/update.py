"""One PPO + CENet update from a rollout: GAE, then epochs of minibatch Adam steps.

Written for one device; `axis_name` names the device axis when the env batch is later split
over devices (pmap/shard_map): gradients, metrics, advantage statistics and the normaliser
update are then averaged over it.
"""

from __future__ import annotations

import functools
from typing import Optional

import jax
import jax.numpy as jnp
import optax
from brax.training import types
from brax.training.acme import running_statistics
from brax.training.agents.ppo.losses import compute_gae

from rl2ac_jax import policy as rl2ac_policy
from rl2ac_jax.cenet import CENetTargets
from train import losses
from train.config import PPOConfig
from train.state import NORMALIZED_KEYS, Networks, TrainingState

# rsl_rl's bounds and factor for the adaptive learning rate.
LR_MIN, LR_MAX, LR_FACTOR = 1e-5, 1e-2, 1.5


def _pmean(x, axis_name: Optional[str]):
    return x if axis_name is None else jax.lax.pmean(x, axis_name)


def make_batch(
    state: TrainingState, data: types.Transition, networks: Networks, ppo: PPOConfig,
    axis_name: Optional[str] = None,
) -> losses.Batch:
    """Transition [T, B, ...] -> Batch [T * B, ...] with GAE advantages and value targets.

    Advantages are GAE's v_s - V(o_t) (brax's compute_gae gives v_s; episodes cut by the time
    limit are not bootstrapped across, as compute_gae does with `truncation`).
    """
    norm = state.normalizer
    nobs = rl2ac_policy.normalize(data.observation, norm.mean, norm.std, ppo.obs_clip)
    last_next = jax.tree.map(lambda x: x[-1], data.next_observation)
    nlast = rl2ac_policy.normalize(last_next, norm.mean, norm.std, ppo.obs_clip)
    critic = functools.partial(networks.critic.apply, state.params.critic)
    values = critic(nobs["state"], nobs["privileged"])  # [T, B]
    bootstrap = critic(nlast["state"], nlast["privileged"])  # [B]

    truncation = data.extras["state_extras"]["truncation"]  # [T, B]
    done = 1.0 - data.discount  # [T, B]
    returns, _ = compute_gae(
        truncation=truncation,
        termination=done * (1.0 - truncation),
        rewards=data.reward,
        values=values,
        bootstrap_value=bootstrap,
        lambda_=ppo.gae_lambda,
        discount=ppo.discount,
    )
    advantage = returns - values
    if ppo.normalize_advantage:
        mean = _pmean(jnp.mean(advantage), axis_name)
        var = _pmean(jnp.mean(jnp.square(advantage - mean)), axis_name)
        advantage = (advantage - mean) / (jnp.sqrt(var) + 1e-8)

    extras = data.extras["policy_extras"]
    batch = losses.Batch(
        state=nobs["state"],
        history=nobs["history"],
        privileged=nobs["privileged"],
        targets=CENetTargets(
            velocity=data.observation["velocity"],
            q_next=data.next_observation["q"],
            # o_{t+1} normalised as the networks see observations (unit variance per entry).
            obs_next=rl2ac_policy.normalize(
                {"state": data.next_observation["state"]}, {"state": norm.mean["state"]},
                {"state": norm.std["state"]}, ppo.obs_clip)["state"],
        ),
        mask=data.discount,
        action=data.action,
        log_prob=extras["log_prob"],
        loc=extras["loc"],
        scale=extras["scale"],
        latent_noise=extras["latent_noise"],
        advantage=advantage,
        returns=returns,
        value=values,
    )
    return jax.tree.map(lambda x: jnp.reshape(x, (-1,) + x.shape[2:]), batch)


def _adapt_learning_rate(opt_state, kl: jax.Array, ppo: PPOConfig):
    """rsl_rl's schedule: lr / 1.5 when KL > 2 desired_kl, lr x 1.5 when KL < desired_kl / 2."""
    lr = opt_state.hyperparams["learning_rate"]
    lr = jnp.where(kl > 2.0 * ppo.desired_kl, jnp.maximum(lr / LR_FACTOR, LR_MIN), lr)
    lr = jnp.where(kl < 0.5 * ppo.desired_kl, jnp.minimum(lr * LR_FACTOR, LR_MAX), lr)
    return opt_state._replace(hyperparams={**opt_state.hyperparams, "learning_rate": lr})


def sgd_step(
    carry, minibatch: losses.Batch, *, networks: Networks, optimizer: optax.GradientTransformation,
    ppo: PPOConfig, axis_name: Optional[str] = None,
):
    """One Adam step on one minibatch; carry = (params, opt_state)."""
    params, opt_state = carry
    grad_fn = jax.value_and_grad(losses.loss, has_aux=True)
    (_, metrics), grads = grad_fn(params, minibatch, networks, ppo)
    grads, metrics = _pmean(grads, axis_name), _pmean(metrics, axis_name)
    if ppo.lr_schedule == "adaptive":
        opt_state = _adapt_learning_rate(opt_state, metrics["ppo/approx_kl"], ppo)
    updates, opt_state = optimizer.update(grads, opt_state, params)
    params = optax.apply_updates(params, updates)
    metrics["ppo/learning_rate"] = opt_state.hyperparams["learning_rate"]
    return (params, opt_state), metrics


def update(
    state: TrainingState,
    data: types.Transition,
    networks: Networks,
    optimizer: optax.GradientTransformation,
    ppo: PPOConfig,
    axis_name: Optional[str] = None,
) -> tuple[TrainingState, dict[str, jax.Array]]:
    """num_epochs x num_minibatches Adam steps on `data` [T, B, ...], then the normaliser update.

    The normaliser is updated after the gradient steps, so the update sees the inputs exactly as
    the behaviour policy saw them.
    """
    batch = make_batch(state, data, networks, ppo, axis_name)
    num_samples = batch.mask.shape[0]
    step = functools.partial(
        sgd_step, networks=networks, optimizer=optimizer, ppo=ppo, axis_name=axis_name
    )

    def epoch(carry, key):
        order = jax.random.permutation(key, num_samples)
        minibatches = jax.tree.map(
            lambda x: jnp.reshape(x[order], (ppo.num_minibatches, -1) + x.shape[1:]), batch
        )
        return jax.lax.scan(step, carry, minibatches)

    key, *epoch_keys = jax.random.split(state.key, ppo.num_epochs + 1)
    (params, opt_state), metrics = jax.lax.scan(
        epoch, (state.params, state.opt_state), jnp.stack(epoch_keys)
    )
    normalizer = state.normalizer
    if ppo.normalize_observations:
        normalizer = running_statistics.update(
            normalizer,
            {k: data.observation[k] for k in NORMALIZED_KEYS},
            pmap_axis_name=axis_name,
        )
    metrics = jax.tree.map(jnp.mean, metrics)
    new_state = state.replace(params=params, opt_state=opt_state, normalizer=normalizer, key=key)
    return new_state, metrics
