"""A policy of the untrained one's structure whose output is fixed: the tests drive the sweeps'
own compiled rollout (eval/programs.py) with it, so they share that program instead of building
their own."""

import jax
import jax.numpy as jnp
import numpy as np

from envs.a1 import constants as c
from eval import policies


def constant_policy(action, q_r):
    """A policy of the untrained one's structure (hence the same compiled rollout) whose output is
    action and q_r whatever it sees: every weight 0, the output layers' biases set."""
    shape = jax.eval_shape(policies.untrained_policy, jax.random.PRNGKey(0))
    zeros = lambda tree: jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), tree)  # noqa: E731

    def set_last(params, mlp, bias):
        layers = params["params"][mlp]
        last = max(layers, key=lambda k: int(k.split("_")[-1]))
        layers[last]["bias"] = jnp.asarray(bias, jnp.float32)
        return params

    cfg = shape.cenet.config  # encoder output: mu_z, log var_z, v_hat, q_r
    enc_bias = np.concatenate([np.zeros(2 * cfg.latent_size + cfg.velocity_size), q_r])
    return shape.replace(
        actor_params=set_last(zeros(shape.actor_params), "MLP_0", action),
        cenet_params=set_last(zeros(shape.cenet_params), "encoder", enc_bias),
        obs_mean=zeros(shape.obs_mean), obs_std=jax.tree.map(lambda x: jnp.ones(x.shape, x.dtype), shape.obs_std),
        q_default=jnp.asarray(c.Q_DEFAULT, jnp.float32))
