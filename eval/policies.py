"""Which policy an evaluation runs: the shipped checkpoint, another one, or an untrained one.

The untrained policy (random initial weights, identity normaliser) exists so that the sweeps
can be exercised where no trained checkpoint is at hand (tests, a fresh clone before training);
results from it mean nothing about locomotion and are labelled as such.
"""

from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp

from envs.a1 import constants
from rl2ac_jax import policy as policy_lib
from rl2ac_jax.cenet import CENet, CENetConfig
from rl2ac_jax.networks import ActorCriticConfig, make_actor


def untrained_policy(key: jax.Array) -> policy_lib.Policy:
    """A policy with freshly initialised CENet and actor (for tests and smoke runs).

    Its actor keeps flax's plain output-layer init (init_output_scale 1), not training's 0.01:
    a policy whose actions depend visibly on the observation tests more than one that stands.
    """
    cenet_cfg, net_cfg = CENetConfig(), ActorCriticConfig(init_output_scale=1.0)
    cenet, actor = CENet(cenet_cfg, obs_size=45), make_actor(net_cfg, 12)
    k1, k2 = jax.random.split(key)
    history, state = jnp.zeros((225,)), jnp.zeros((45,))
    cenet_params = cenet.init(k1, history, jnp.zeros((cenet_cfg.latent_size,)))
    actor_params = actor.init(k2, state, jnp.zeros((3,)), jnp.zeros((cenet_cfg.latent_size,)))
    return policy_lib.Policy(
        cenet_params=cenet_params,
        actor_params=actor_params,
        obs_mean={"state": jnp.zeros(45), "history": jnp.zeros(225)},
        obs_std={"state": jnp.ones(45), "history": jnp.ones(225)},
        q_default=jnp.asarray(constants.Q_DEFAULT, jnp.float32),
        cenet=cenet,
        actor=actor,
        obs_clip=None,
    )


def default_checkpoint(terrain: bool) -> tuple[pathlib.Path, str]:
    """(path, note) of the shipped policy an experiment runs without --checkpoint: the flat one,
    or on terrain the rough one when shipped. note says when terrain falls back."""
    if terrain and policy_lib.ROUGH_CHECKPOINT.is_dir():
        return policy_lib.ROUGH_CHECKPOINT, ""
    note = (f"note: {policy_lib.ROUGH_CHECKPOINT.name} is not shipped yet: running the flat-ground "
            "policy on terrain, whose stairs results mean little" if terrain else "")
    return policy_lib.DEFAULT_CHECKPOINT, note


def resolve(checkpoint: str | None, terrain: bool = False) -> tuple[policy_lib.Policy, str]:
    """(policy, label). checkpoint: a path, "untrained", or None for the shipped policy (the
    rough-terrain one for an experiment on terrain, when shipped: `default_checkpoint`).

    Raises CheckpointError (one line) for a missing or corrupt checkpoint.
    """
    if checkpoint == "untrained":
        return untrained_policy(jax.random.PRNGKey(0)), "untrained (random weights)"
    path = pathlib.Path(checkpoint) if checkpoint else default_checkpoint(terrain)[0]
    return policy_lib.load_policy(path, q_default=constants.Q_DEFAULT), str(path)


def resolve_or_exit(checkpoint: str | None) -> tuple[policy_lib.Policy, str]:
    """resolve for a `python -m eval` runner: a bad checkpoint is a one-line error and exit 2."""
    import sys

    from rl2ac_jax.checkpoint_io import CheckpointError

    try:
        return resolve(checkpoint)
    except (CheckpointError, FileNotFoundError, ValueError) as e:
        print(f"error: {str(e).splitlines()[0] if str(e) else type(e).__name__} "
              "(pass --checkpoint PATH, or --checkpoint untrained for a smoke run)", file=sys.stderr)
        raise SystemExit(2)
