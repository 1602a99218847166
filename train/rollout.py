"""Collecting experience: the stochastic behaviour policy and brax's unroll."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax import envs
from brax.training import acting, types
from brax.training.acme import running_statistics

from rl2ac_jax import policy as rl2ac_policy
from train.config import PPOConfig
from train.state import Networks, Params

# state.info entries kept per step (from brax's EpisodeWrapper).
EXTRA_FIELDS = ("truncation", "episode_metrics", "episode_done")


def make_behaviour_policy(
    networks: Networks,
    params: Params,
    normalizer: running_statistics.RunningStatisticsState,
    ppo: PPOConfig,
) -> types.Policy:
    """(obs [B, ...], key) -> (a [B, 12] ~ π(· | o_t, v̂_t, z_t), extras).

    extras (all [B, ...]) are what PPO needs later: the latent noise ε [B, 16] (the update
    recomputes z = μ + σ·ε with the same ε, so the first ratio is exactly 1), log π(a) [B],
    and the Normal's loc and scale [B, 12] (for the KL of the adaptive learning rate).
    """
    latent_size = networks.cenet.config.latent_size

    def policy(obs, key):
        k_latent, k_action = jax.random.split(key)
        nobs = rl2ac_policy.normalize(obs, normalizer.mean, normalizer.std, ppo.obs_clip)
        noise = jax.random.normal(k_latent, nobs["history"].shape[:-1] + (latent_size,))
        actor_noise = noise if ppo.sample_latent else jnp.zeros_like(noise)
        (loc, scale), _ = rl2ac_policy.forward(
            networks.cenet,
            networks.actor,
            params.cenet,
            params.actor,
            nobs["state"],
            nobs["history"],
            actor_noise,
            obs["velocity"] if ppo.oracle_velocity else None,
        )
        action = loc + scale * jax.random.normal(k_action, loc.shape)
        log_prob = networks.action_dist.log_prob((loc, scale), action)
        extras = {"latent_noise": noise, "log_prob": log_prob, "loc": loc, "scale": scale}
        return action, extras

    return policy


def collect(
    env: envs.Env,
    env_state: envs.State,
    policy: types.Policy,
    key: jax.Array,
    unroll_length: int,
) -> tuple[envs.State, types.Transition]:
    """Runs `unroll_length` steps of the batched env; the Transition's leaves are [T, B, ...].

    A step whose simulation diverged (a NaN or inf anywhere in its transition, e.g. the reward
    of a robot whose state blew up) is a termination with every non-finite entry set to 0, so
    the update never sees a NaN; state_extras["diverged"] [T, B] marks it. The env itself ends
    such an episode (the A1 env's `nonfinite` fall rule) and resets the robot.
    """
    env_state, data = acting.generate_unroll(
        env, env_state, policy, key, unroll_length, extra_fields=EXTRA_FIELDS
    )
    return env_state, finite_transition(data)


def finite_transition(data: types.Transition) -> types.Transition:
    """data [T, B, ...] with each step that holds a non-finite entry ended (discount 0, no
    truncation) and its non-finite entries zeroed; state_extras["diverged"] [T, B] is 1 there."""
    T, B = data.reward.shape[:2]
    diverged = jnp.zeros((T, B), bool)
    for x in jax.tree.leaves(data):
        if jnp.issubdtype(x.dtype, jnp.inexact):
            diverged |= ~jnp.all(jnp.isfinite(x).reshape(T, B, -1), axis=-1)
    zeroed = jax.tree.map(
        lambda x: jnp.where(jnp.isfinite(x), x, 0.0) if jnp.issubdtype(x.dtype, jnp.inexact) else x, data)
    state_extras = dict(zeroed.extras["state_extras"])
    state_extras["truncation"] = jnp.where(diverged, 0.0, state_extras["truncation"])
    state_extras["diverged"] = diverged.astype(data.reward.dtype)
    return zeroed._replace(
        discount=jnp.where(diverged, 0.0, zeroed.discount),
        extras={**zeroed.extras, "state_extras": state_extras},
    )


def rollout_metrics(data: types.Transition) -> dict[str, jax.Array]:
    """Per-iteration statistics of the episodes that ended in this unroll.

    episode/reward, episode/length and reward/<name> are per-episode sums averaged over the
    finished episodes (0 when none finished: see episode/count); episode/fall and
    termination/<rule> are the fractions of the finished episodes that ended in a fall / by that
    rule (the env's 0/1 metrics, summed over an episode); step/reward is the mean per-step
    reward of the whole unroll, step/reward_positive the share of its steps with a reward > 0:
    under only_positive clipping the others carry no signal (studies/reward_at_init.py: at
    the initial action std of 1.0 about 2% of steps do). terrain/level (envs with a
    "terrain_level" metric) is the mean difficulty level of all robots over the unroll, the
    curriculum's progress as legged_gym logs it; terrain/level/<type> the same over the robots
    on one column type (the env's terrain_on/<type>, terrain_level/<type> metrics), which shows
    the type that holds the mean back; terrain/fall/<type> the fall fraction of the episodes
    that ended on that type (0 when none did).
    """
    extras = data.extras["state_extras"]
    finished = extras["episode_done"]  # [T, B]
    count = jnp.sum(finished)

    def over_finished(x: jax.Array) -> jax.Array:
        return jnp.sum(x * finished) / jnp.maximum(count, 1.0)

    episode = extras["episode_metrics"]
    metrics = {
        "episode/count": count,
        "episode/reward": over_finished(episode["sum_reward"]),
        "episode/length": over_finished(episode["length"]),
        "step/reward": jnp.mean(data.reward),
        "step/reward_positive": jnp.mean((data.reward > 0).astype(jnp.float32)),
    }
    if "diverged" in extras:  # robots whose simulation blew up in this unroll (reset, not learned from)
        metrics["step/diverged"] = jnp.sum(extras["diverged"])
    for name, value in episode.items():
        if name.startswith(("reward/", "termination/")):
            metrics[name] = over_finished(value)
    if "fall" in episode:
        metrics["episode/fall"] = over_finished(episode["fall"])
    if "terrain_level" in episode:  # each robot's level in its current episode: sum / length
        level = episode["terrain_level"] / jnp.maximum(episode["length"], 1.0)  # [T, B]
        metrics["terrain/level"] = jnp.mean(level)  # legged_gym's mean terrain level
        for name in episode:  # per column type: the mean level of the robots on that type
            if name.startswith("terrain_on/"):
                kind = name[len("terrain_on/"):]
                on = episode[name] > 0  # [T, B]: this robot's current episode is on that type
                per_robot = episode[f"terrain_level/{kind}"] / jnp.maximum(episode[name], 1.0)
                metrics[f"terrain/level/{kind}"] = jnp.sum(per_robot * on) / jnp.maximum(jnp.sum(on), 1.0)
                if "fall" in episode:  # which type the falls come from
                    ended = finished * on
                    metrics[f"terrain/fall/{kind}"] = jnp.sum(episode["fall"] * ended) / jnp.maximum(jnp.sum(ended), 1.0)
    return metrics

