"""Velocity commands c_t = (vx, vy, yaw rate) of the A1 env (Section V-A's base velocity commands,
legged_gym's sampling): uniform in EnvConfig's ranges per episode, with stairs ranges on the
grid's stairs columns, and legged_gym's heading mode, in which the yaw-rate command steers the
robot to a sampled heading (EnvConfig.command_mode; envs/a1/env.py says when each applies)."""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from envs.a1.config import HEADING_GAIN, EnvConfig


def sample_command(config: EnvConfig, key: jax.Array, stairs: Optional[jax.Array] = None) -> jax.Array:
    """A command [3] uniform in the config's ranges; where `stairs` (bool [], the robot's tile is a
    stairs column) holds, vx and vy come from stairs_command_x / _y where those are given."""
    lo = jnp.array([config.command_x[0], config.command_y[0], config.command_yaw[0]])
    hi = jnp.array([config.command_x[1], config.command_y[1], config.command_yaw[1]])
    if stairs is not None and (config.stairs_command_x or config.stairs_command_y):
        x = config.stairs_command_x or config.command_x
        y = config.stairs_command_y or config.command_y
        lo = jnp.where(stairs, jnp.array([x[0], y[0], config.command_yaw[0]]), lo)
        hi = jnp.where(stairs, jnp.array([x[1], y[1], config.command_yaw[1]]), hi)
    return jax.random.uniform(key, (3,), minval=lo, maxval=hi)


def sample_heading(config: EnvConfig, key: jax.Array) -> jax.Array:
    """A target heading [] (rad) in [-pi, pi); 0 when the command mode does not use one."""
    if not config.heading_command:
        return jnp.float32(0.0)
    return jax.random.uniform(jax.random.fold_in(key, 1), (), minval=-np.pi, maxval=np.pi)


def follow_heading(config: EnvConfig, command: jax.Array, heading: jax.Array, yaw: jax.Array) -> jax.Array:
    """command [3] with its yaw rate clip(HEADING_GAIN wrap(heading - yaw)) in heading mode, else as is."""
    if not config.heading_command:
        return command
    error = jnp.arctan2(jnp.sin(heading - yaw), jnp.cos(heading - yaw))
    lo, hi = config.command_yaw
    return command.at[2].set(jnp.clip(HEADING_GAIN * error, lo, hi))
