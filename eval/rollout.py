"""Rollouts as Algorithm 1 runs them: policy + CENet at 50 Hz, the controller at 1 kHz in the env.

One jitted call runs a whole batch of robots x disturbances x controller settings: the env is
in "rl2ac" mode for every robot, and a per-robot `adapt` flag (0: Original / Baseline, i.e. PD
exactly; 1: Proposed) picks the mode, so the three modes of Section VI share one program.
"""

from __future__ import annotations


import jax
import jax.numpy as jnp
from flax import struct

from envs.a1 import constants
from envs.a1 import model as a1_model
from envs.a1.env import VmapEnv
from rl2ac_jax import policy as policy_lib


@struct.dataclass
class Record:
    """What the paper plots, per policy step; a rollout stacks these to [T, B, ...]."""

    v_body: jax.Array  # [3] true base velocity, body frame (m/s)
    w_z: jax.Array  # [] yaw rate (rad/s)
    pos: jax.Array  # [3] base position, world (m)
    yaw: jax.Array  # [] heading (rad)
    gravity: jax.Array  # [3] projected gravity (Fig. 12)
    com_xy: jax.Array  # [2] whole-robot centre of mass, world xy (its ground projection)
    q: jax.Array  # [12] joint positions
    q_ref: jax.Array  # [12] q_r + q_default from the CENet
    a: jax.Array  # [12] joint targets q_default + 0.25 clip(action)
    k_hat: jax.Array  # [12] K_hat (diagonal; the diagonal of K_hat for "full")
    tau_comp: jax.Array  # [12] compensation torque of the last substep
    contact: jax.Array  # [4] foot contacts FR, FL, RR, RL (gait diagram)
    alive: jax.Array  # [] 1 until the robot first falls (leaving its terrain tile is not a fall)


def k_hat_diagonal(ctrl) -> jax.Array:
    """K_hat per joint [B, 12]: itself for "diagonal", its diagonal for "full" ([B, 12, 12]);
    zeros for a law without one (rl2ac_jax/laws.py: pd, integral, dob)."""
    if not hasattr(ctrl, "k_hat"):
        return jnp.zeros_like(ctrl.tau_comp)
    return ctrl.k_hat if ctrl.k_hat.ndim == 2 else jnp.diagonal(ctrl.k_hat, axis1=-2, axis2=-1)


def joint_targets(env, out: policy_lib.PolicyOutput) -> jax.Array:
    """a = q_default + 0.25 clip(action) [B, 12], as the env applies it."""
    clip = env.config.action_clip
    return env.q_default + constants.ACTION_SCALE * jnp.clip(out.action, -clip, clip)


def record(env, in_axes):
    """The default per-step record: Record (what Sections VI-VII plot)."""
    ids = env.ids
    contact = jax.vmap(lambda m, d: a1_model.foot_contact(m, d, ids=ids), in_axes=(in_axes, 0))

    def rec(model, state, out, alive):
        d, ctrl = state.pipeline_state, state.info["ctrl"]
        return Record(
            v_body=state.obs["velocity"],
            w_z=d.qvel[:, 5],
            pos=d.qpos[:, :3],
            yaw=a1_model.yaw(d.qpos[:, 3:7]),
            gravity=jax.vmap(a1_model.projected_gravity)(d.qpos[:, 3:7]),
            com_xy=d.subtree_com[:, ids.trunk_body, :2],
            q=d.qpos[:, 7:19],
            q_ref=out.q_ref,
            a=joint_targets(env, out),
            k_hat=k_hat_diagonal(ctrl),
            tau_comp=ctrl.tau_comp,
            contact=contact(model, d),
            alive=alive,
        )

    return rec


def make_rollout(env, in_axes, num_steps: int, record_fn=None):
    """jit((policy, model, state) -> (final state, records [T, B, ...])) for `num_steps` steps.

    model: the batched mjx.Model (disturbance.batch_model) with its static `in_axes`; it is an
    argument, not a constant, so one compiled program serves every batch of the same shape.
    record_fn: (model, state, policy output, alive) -> pytree per step; default `record`.
    """
    rec_fn = record_fn or record(env, in_axes)

    def run(policy: policy_lib.Policy, model, state):
        venv = VmapEnv(env, model, in_axes)

        def body(carry, _):
            state, alive = carry
            out = policy_lib.act(policy, state.obs)
            state = venv.step(state, jnp.concatenate([out.action, out.q_r], axis=-1))
            # metrics["fall"], not done: done also flags a truncation (a robot that walked off its
            # tile, envs/a1/env.py), which without auto_reset walks on and is not a fall
            alive = alive * (1.0 - state.metrics["fall"])
            return (state, alive), rec_fn(model, state, out, alive)

        (state, _), recs = jax.lax.scan(body, (state, jnp.ones(state.done.shape)), None, num_steps)
        return state, recs

    return jax.jit(run)
