"""Deterministic evaluation during training (brax's acting.Evaluator, one episode per env)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.training import acting

from rl2ac_jax import policy as rl2ac_policy
from train import loop
from train.loop import Trainer
from train.state import TrainingState


def make_eval_policy(trainer: Trainer):
    """(params, normalizer) -> brax Policy taking the actor's mean with z = μ_z."""
    networks, clip = trainer.networks, trainer.config.ppo.obs_clip

    def eval_policy_fn(policy_params):
        params, normalizer = policy_params

        def policy(obs, key):
            del key
            nobs = rl2ac_policy.normalize(obs, normalizer.mean, normalizer.std, clip)
            noise = jnp.zeros(
                nobs["history"].shape[:-1] + (networks.cenet.config.latent_size,)
            )
            (loc, _), _ = rl2ac_policy.forward(
                networks.cenet, networks.actor, params.cenet, params.actor,
                nobs["state"], nobs["history"], noise,
            )
            return loc, {}

        return policy

    return eval_policy_fn


def make_evaluator(trainer: Trainer, key: jax.Array) -> acting.Evaluator:
    """An Evaluator over config.num_eval_envs envs of config.episode_length steps."""
    config = dataclasses.replace(trainer.config, num_envs=trainer.config.num_eval_envs)
    eval_env = trainer.wrap_fn(trainer.base_env, config, loop.wrap_key(config))
    return acting.Evaluator(
        eval_env,
        make_eval_policy(trainer),
        num_eval_envs=config.num_eval_envs,
        episode_length=config.episode_length,
        action_repeat=1,
        key=key,
    )


def evaluate(evaluator: acting.Evaluator, state: TrainingState) -> dict[str, float]:
    """eval/episode_reward, eval/episode_reward/<name>, eval/avg_episode_length, ..."""
    metrics = evaluator.run_evaluation((state.params, state.normalizer), training_metrics={})
    return {k: float(v) for k, v in metrics.items()}
