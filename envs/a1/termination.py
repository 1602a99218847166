"""The A1 env's fall rules: which ones are on (EnvConfig) and each one's verdict for one robot.

Episodes end on a fall (terminated, `termination`: the trunk touching the ground, as legged_gym
terminates on base contact; the trunk below EnvConfig.termination.fall_height above the ground
(`base_height`); the trunk tilted past tilt_limit; optionally a knee below knee_height) or at
episode_length steps (truncated: `info["truncation"] = 1`, kept apart from a fall). A kneeling
robot trips none of these.
"""

from __future__ import annotations

import jax.numpy as jnp

from envs.a1 import model as a1_model


def rule_names(cfg) -> tuple[str, ...]:
    """Names of the active fall rules of EnvConfig `cfg`, in the order rules() returns them."""
    names = (("height",) if cfg.termination.fall_height > 0 else ()) + ("tilt",)
    names += ("trunk_contact",) if cfg.termination.trunk_contact else ()
    return names + (("knee",) if cfg.termination.knee_height > 0 else ()) + ("nonfinite",)


def rules(cfg, ground, ids, data, scan_x, scan_y, height=None) -> dict:
    """Each active fall rule -> bool []: a fall is any of them (a kneeling robot trips none).

    ground: the env's ground (envs/a1/ground.py); ids: a1_model.model_ids; data: mjx.Data of one
    robot; scan_x, scan_y: the height scan's grid (base height on a terrain); height: the base
    height if already computed."""
    qpos = data.qpos
    gravity = a1_model.quat_rotate_inv(qpos[3:7], jnp.array([0.0, 0.0, -1.0]))
    out = {}
    if cfg.termination.fall_height > 0:  # 0: off (the evaluation's rule, eval.programs.EVAL_FALL_HEIGHT)
        out["height"] = (ground.base_height(qpos, scan_x, scan_y) if height is None else height) < cfg.termination.fall_height
    out["tilt"] = gravity[2] > -jnp.cos(cfg.termination.tilt_limit)
    if cfg.termination.trunk_contact:
        corners = a1_model.trunk_corners(data, ids)  # [8, 3]
        out["trunk_contact"] = jnp.min(corners[:, 2] - ground.height(corners[:, :2])) < cfg.termination.trunk_contact_height
    if cfg.termination.knee_height > 0:
        knees = a1_model.knee_positions(data, ids)
        out["knee"] = jnp.min(knees[:, 2] - ground.height(knees[:, :2])) < cfg.termination.knee_height
    out["nonfinite"] = ~(jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(data.qvel)))  # diverged: a fall
    return out
