"""Building and batching the training env.

Two ways to get a batched, auto-resetting env whose state.info carries "truncation",
"episode_metrics" and "episode_done" (what the rollout reads):

- "brax": brax's training wrapper (vmap, EpisodeWrapper, AutoResetWrapper) around a plain env.
- "env": the env's own `training_env(env, num_envs, rng)` (rl2ac_a1: Table II model
  randomization per env slot; the env resets itself on done and sets info["truncation"]),
  plus `EpisodeStatsWrapper` for the per-episode sums. brax's AutoResetWrapper must not go on
  top of a self-resetting env: it would swap in its stale first state and keep the new info.

"auto" picks "env" when the env's module defines `training_env`, else "brax".
"""

from __future__ import annotations

import importlib
import sys
from typing import Callable

import jax
import jax.numpy as jnp
from brax import envs
from brax.envs.wrappers import training as brax_training

from train.config import A1_ENV_NAME, ConfigError, TrainConfig

# (unbatched env, config, PRNG key for per-slot randomization) -> batched env
WrapFn = Callable[[envs.Env, TrainConfig, jax.Array], envs.Env]


def make_env(config: TrainConfig) -> envs.Env:
    """The registered env `config.env_name` with TrainConfig.env_arguments: rl2ac_a1's EnvConfig
    (--env.*, the physics and terrain shorthands), another env's env_kwargs."""
    kwargs = config.env_arguments()
    if config.env_name == A1_ENV_NAME and config.env_kwargs:
        print("train: --env-kwargs with rl2ac_a1's flat names is deprecated; use --env.<group>.<field> "
              "(python -m train --help lists them)", file=sys.stderr)
    registry = getattr(envs, "_envs", {})  # brax's name -> class table
    if config.env_name not in registry:
        importlib.import_module("envs")  # registers the project's envs (rl2ac_a1)
    if config.env_name not in registry:
        raise ConfigError(f"unknown environment {config.env_name!r}")
    try:
        return envs.get_environment(config.env_name, **kwargs)
    except (TypeError, ValueError) as e:  # bad env kwargs
        message = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ConfigError(f"env {config.env_name!r}: {message}") from e


def brax_wrap(env: envs.Env, config: TrainConfig, key: jax.Array) -> envs.Env:
    """vmap + EpisodeWrapper(config.episode_length) + AutoResetWrapper."""
    del key
    return brax_training.wrap(env, episode_length=config.episode_length, action_repeat=1)


def _training_env_of(env: envs.Env):
    return getattr(sys.modules.get(type(env.unwrapped).__module__), "training_env", None)


def env_wrap(env: envs.Env, config: TrainConfig, key: jax.Array) -> envs.Env:
    """The env's own `training_env(env, num_envs, key)` + EpisodeStatsWrapper."""
    training_env = _training_env_of(env)
    if training_env is None:
        raise ConfigError(f"{type(env.unwrapped).__name__}'s module defines no training_env")
    env_config = getattr(env.unwrapped, "config", None)
    length = getattr(env_config, "episode_length", config.episode_length)
    if length != config.episode_length:
        raise ConfigError(
            f"the env's episode_length is {length} but config.episode_length is "
            f"{config.episode_length}: pass --env.episode-length {config.episode_length}"
        )
    return EpisodeStatsWrapper(training_env(env, config.num_envs, key))


def choose_wrap(env: envs.Env, config: TrainConfig) -> WrapFn:
    if config.wrapper == "brax":
        return brax_wrap
    if config.wrapper == "env" or _training_env_of(env) is not None:
        return env_wrap
    return brax_wrap


def slot_fields(env: envs.Env) -> dict:
    """A batched env's per-slot model fields ({name: [num_envs, ...]}, the A1's Table II
    randomization), {} for an env without them (brax's wrappers, an unrandomized batch)."""
    get = getattr(env, "slot_fields", None)
    return get() if callable(get) else {}


def bind_slot_fields(env: envs.Env, fields: dict) -> envs.Env:
    """`env` with its per-slot model fields set to `fields` (inside a jitted program, where they
    are arguments rather than constants); `env` itself when there are none."""
    return env.with_slot_fields(fields) if fields else env


class EpisodeStatsWrapper:
    """Per-episode sums (reward, length, each metric) for a batched env that resets itself.

    Adds, as brax's EpisodeWrapper does, info["episode_metrics"] ({"sum_reward", "length",
    <metric>: [B]}), info["episode_done"] [B] and info["steps"] [B] (steps into the episode,
    read by brax's EvalWrapper). They are taken out of info before the inner step (the env
    rebuilds its info on reset) and put back after it.
    """

    KEYS = ("episode_metrics", "episode_done", "steps")

    def __init__(self, env):
        self.env = env

    def __getattr__(self, name):
        return getattr(self.env, name)

    @property
    def unwrapped(self):
        return self.env.unwrapped

    def with_slot_fields(self, fields: dict) -> "EpisodeStatsWrapper":
        return EpisodeStatsWrapper(self.env.with_slot_fields(fields))

    def reset(self, rng: jax.Array, **kwargs) -> envs.State:
        """kwargs go to the inner reset (the A1 env's tile=, train/curriculum_state.py)."""
        state = self.env.reset(rng, **kwargs)
        zeros = jnp.zeros_like(state.reward)
        stats = {"sum_reward": zeros, "length": zeros, **{k: zeros for k in state.metrics}}
        info = {**state.info, "episode_metrics": stats, "episode_done": zeros, "steps": zeros}
        return state.replace(info=info)

    def step(self, state: envs.State, action: jax.Array) -> envs.State:
        info = dict(state.info)
        stats, prev_done, _ = (info.pop(k) for k in self.KEYS)
        nstate = self.env.step(state.replace(info=info), action)
        values = {"sum_reward": nstate.reward, "length": jnp.ones_like(nstate.reward),
                  **nstate.metrics}
        # where, not a product: a diverged step's NaN (zeroed here) must not outlive its episode
        values = {k: jnp.where(jnp.isfinite(v), v, 0.0) for k, v in values.items()}
        stats = {k: jnp.where(prev_done > 0, 0.0, stats[k]) + values[k] for k in stats}
        info = {**nstate.info, "episode_metrics": stats, "episode_done": nstate.done,
                "steps": stats["length"]}
        return nstate.replace(info=info)
