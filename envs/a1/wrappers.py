"""Batching the A1 env: `VmapEnv` (a batch of robots with per-robot model fields) and
`training_env` (Table II model randomization per env slot, legged_gym's)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.envs.base import State

from envs.a1 import randomize


class VmapEnv:
    """A batch of robots with per-robot model fields: `jax.vmap(step, in_axes=(in_axes, 0, 0))`.

    model/in_axes: a batched mjx.Model and its in_axes (randomize.randomize_model,
    disturbance.batch_model); None: the env's nominal model for every robot.
    """

    def __init__(self, env, model=None, in_axes=None):
        self.env = env
        self.model = env.mjx_model if model is None else model
        self.in_axes = None if model is None else in_axes
        self._step = jax.vmap(env.step_with_model, in_axes=(self.in_axes, 0, 0))

    @property
    def unwrapped(self):
        return self.env

    @property
    def action_size(self):
        return self.env.action_size

    @property
    def observation_size(self):
        return self.env.observation_size

    def reset(self, rng, disturbance=None, ctrl_params=None, ctrl_axes=None, command=None, adapt=None,
              tile=None) -> State:
        """A batch of new episodes.

        rng [B, 2]; disturbance: None or batched [B] (disturbance.stack; its payloads must be in
        this VmapEnv's model); ctrl_params: RL2AC settings, shared by every robot unless
        ctrl_axes (controller.vmap_axes) marks fields batched [B]; command: a fixed [3] for all
        robots, [B, 3] per robot, or None (sampled per episode); adapt: None or [B] 0/1
        (0: RL2AC's compensation off for that robot); tile: None (random per robot), a (level,
        column) [2] for all robots or [B, 2] per robot (`A1Env.tile`), kept across auto-resets.
        """
        B = rng.shape[0]
        ctrl_params = self.env.ctrl_params if ctrl_params is None else ctrl_params
        dist_axes = None if disturbance is None else 0
        fixed = command is not None
        cmd = jnp.broadcast_to(jnp.asarray(command if fixed else jnp.zeros(3), jnp.float32), (B, 3))
        adapt = jnp.ones(B) if adapt is None else jnp.asarray(adapt, jnp.float32)
        has_tile = tile is not None
        tile = jnp.broadcast_to(jnp.asarray(tile if has_tile else jnp.zeros(2), jnp.int32), (B, 2))
        reset = jax.vmap(
            lambda model, key, dist, params, command_i, adapt_i, tile_i: self.env.reset(
                key, model=model, disturbance=dist, ctrl_params=params, command=command_i if fixed else None,
                adapt=adapt_i, tile=tile_i if has_tile else None),
            in_axes=(self.in_axes, 0, dist_axes, ctrl_axes, 0, 0, 0),
        )
        return reset(self.model, rng, disturbance, ctrl_params, cmd, adapt, tile)

    def step(self, state: State, action: jax.Array) -> State:
        return self._step(self.model, state, action)

    def slot_fields(self) -> dict:
        """The model's per-robot fields {name: [B, ...]} (in_axes 0); {} for the nominal model.
        A jitted program that takes them as an argument (`with_slot_fields` inside it) does not
        hold them as constants, so its compiled form is the same for every seed's randomization."""
        if self.in_axes is None:
            return {}

        def batched(name):  # in_axes 0 on an array field (static fields keep the model's values)
            axis = getattr(self.in_axes, name)
            return type(axis) is int and axis == 0 and hasattr(getattr(self.model, name), "shape")

        return {f.name: getattr(self.model, f.name) for f in dataclasses.fields(self.in_axes) if batched(f.name)}

    def with_slot_fields(self, fields: dict) -> "VmapEnv":
        """This batch with its per-robot fields replaced by `fields` (as `slot_fields` gives them)."""
        return VmapEnv(self.env, self.model.replace(**fields), self.in_axes) if fields else self


def training_env(env, num_envs: int, rng: jax.Array) -> VmapEnv:
    """`num_envs` robots with Table II model randomization, fixed per env slot (legged_gym)."""
    model, in_axes = randomize.randomize_model(env.mjx_model, jax.random.split(rng, num_envs))
    return VmapEnv(env, model, in_axes)
