"""Velocity commands c_t = (vx, vy, yaw rate) of the A1 env (Section V-A's base velocity commands,
legged_gym's sampling): uniform in EnvConfig's ranges per episode, with stairs ranges on the
grid's stairs columns, and legged_gym's heading mode, in which the yaw-rate command steers the
robot to a sampled heading.

EnvConfig.commands.mode: "yaw_rate" samples (vx, vy, yaw rate) from the ranges;
"heading" (legged_gym's heading_command) samples a target heading in [-pi, pi) instead of the
yaw rate and sets the yaw-rate command every step to clip(0.5 wrap(heading - yaw)), so a robot
turns to a heading and then walks straight. "auto" (default) is heading with the terrain
curriculum and yaw_rate otherwise: under yaw-rate commands most robots walk circles of radius
|v_xy| / |yaw rate| and end nearer their spawn point than the curriculum's demotion distance
(|cmd_xy| episode_s / 2) however well they track, so the curriculum cannot rise. The policy sees
the yaw-rate command either way; fixed commands (evaluation) are kept as given.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from envs.a1.config import HEADING_GAIN, EnvConfig


def sample_command(config: EnvConfig, key: jax.Array, stairs: Optional[jax.Array] = None) -> jax.Array:
    """A command [3] uniform in the config's ranges; where `stairs` (bool [], the robot's tile is a
    stairs column) holds, vx and vy come from stairs_command_x / _y where those are given."""
    lo = jnp.array([config.commands.x[0], config.commands.y[0], config.commands.yaw[0]])
    hi = jnp.array([config.commands.x[1], config.commands.y[1], config.commands.yaw[1]])
    if stairs is not None and (config.commands.stairs_x or config.commands.stairs_y):
        x = config.commands.stairs_x or config.commands.x
        y = config.commands.stairs_y or config.commands.y
        lo = jnp.where(stairs, jnp.array([x[0], y[0], config.commands.yaw[0]]), lo)
        hi = jnp.where(stairs, jnp.array([x[1], y[1], config.commands.yaw[1]]), hi)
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
    lo, hi = config.commands.yaw
    return command.at[2].set(jnp.clip(HEADING_GAIN * error, lo, hi))
