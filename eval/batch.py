"""One batch of robots for one jitted rollout: rows -> the arrays `VmapEnv.reset` takes.

A Row is one robot of an experiment: the group it reports to, its index within that group, its
disturbance (data,
envs/a1/disturbance.py), its fixed command (vx, vy, yaw rate), its adapt flag (False: the law's
compensation is off, so the robot runs the PD law of Eq. 2 exactly, Section VI's Original /
Baseline; True: Proposed, Eq. 15), the per-robot settings of its law (RL2AC: kappa of Eq. 12,
lambda0 and k0 of Eq. 14) and its terrain tile. `build` stacks rows into a Batch (the
`(model, in_axes)` pattern: only the batched model fields carry a robot axis): the disturbances [B], the mjx.Model with each robot's payload and
its in_axes, the reset keys [B, 2], commands [B, 3], adapt flags [B], the law's Params with the
per-robot fields [B] and their vmap axes, and the tiles [B, 2]. eval/sweeps.py and
eval/mechanism.py both build their batches here; eval/programs.py compiles the programs that
run them.

Paired robots: a row's reset key is fold_in(PRNGKey(seed), robot), a function of the seed and
the robot's index within its group only, not of its batch, chunk or program. Robot i of every
group (every condition and mode, whatever law it runs) therefore starts from the same initial
joint angles and heading, with the same Table II actuator factors and the same observation-noise
stream, so per-robot differences between groups are paired differences.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from envs.a1 import disturbance as dist_lib
from envs.a1.env import A1Env
from rl2ac_jax import pytree_params

# Per-robot settings each law's Params takes from a row (vmapped: one program serves any grid).
# RL2AC's k_hat_max is the projection bound on |K_hat| (controller.Params; None there is inf here),
# sigma the leakage of K_hat (0: the paper's Eq. 12).
LAW_FIELDS = {"rl2ac": ("kappa", "lambda0", "k0", "gamma0", "k_hat_max", "sigma"),
              "rl2ac_ungated": ("kappa", "lambda0", "k0", "gamma0", "k_hat_max", "sigma"),
              "integral": ("ki", "tau_i_max", "swing_leak"), "integral_now": ("ki", "tau_i_max", "swing_leak"),
              "dob": ("cutoff", "d_max", "inertia_scale"), "dob_now": ("cutoff", "d_max", "inertia_scale"), "pd": ()}


@dataclasses.dataclass(frozen=True)
class Row:
    """One robot: its group (index into the experiment's groups) and what it runs with."""

    group: int
    disturbance: dist_lib.Disturbance
    command: tuple[float, float, float] = (0.5, 0.0, 0.0)
    adapt: bool = False
    settings: dict = dataclasses.field(default_factory=dict)  # LAW_FIELDS of its law; missing: the env's
    tile: Optional[tuple[str, int]] = None  # (tile type, level) of the env's terrain grid; None: flat
    robot: int = 0  # index within its group: the same robot (reset key) in every group


@dataclasses.dataclass(frozen=True)
class Batch:
    """B robots as `VmapEnv.reset` takes them; `in_axes` and `axes` are static (0 / None leaves)."""

    model: Any  # mjx.Model, fields batched [B] where in_axes is 0
    in_axes: Any  # mjx.Model of 0 / None
    disturbance: dist_lib.Disturbance  # [B]
    keys: jax.Array  # [B, 2]
    command: jax.Array  # [B, 3]
    adapt: jax.Array  # [B] 0 / 1
    params: Any  # the law's Params, LAW_FIELDS batched [B]
    axes: Any  # Params of 0 / None (pytree_params.vmap_axes)
    tiles: jax.Array  # [B, 2] int32 (level, column)

    @property
    def size(self) -> int:
        return int(self.keys.shape[0])

    def reset_args(self) -> tuple:
        """The arrays of `programs.Program.reset`, in its order."""
        return self.model, self.keys, self.disturbance, self.params, self.command, self.adapt, self.tiles


def law_params(env: A1Env, rows: Sequence[Row]) -> tuple:
    """(the env's law Params with each row's settings [B], its vmap axes)."""
    law = env.config.law
    fields = LAW_FIELDS.get(law)
    if fields is None:
        raise ValueError(f"law {law!r} has no per-robot settings here; choose from {tuple(LAW_FIELDS)}")
    unknown = sorted({k for r in rows for k in r.settings} - set(fields))
    if unknown:
        raise ValueError(f"settings {unknown} are not per-robot fields of law {law!r}; choose from {fields}")
    base = env.ctrl_params
    default = {f: np.inf if getattr(base, f) is None else getattr(base, f) for f in fields}
    values = [{f: float(r.settings.get(f, default[f])) for f in fields} for r in rows]
    for v in {tuple(sorted(v.items())) for v in values}:  # each robot's settings, validated as one robot's
        base.replace(**dict(v))
    per_robot = {f: jnp.asarray([v[f] for v in values], jnp.float32) for f in fields}
    params = pytree_params.replace_unchecked(base, **per_robot)  # [B] leaves: not one robot's settings
    return params, pytree_params.vmap_axes(params, *fields)


def robot_keys(seed: int, robots: Sequence[int]) -> jax.Array:
    """Reset keys [B, 2]: fold_in(PRNGKey(seed), robot) per row (paired robots, module doc)."""
    if any(int(r) < 0 for r in robots):
        raise ValueError(f"robot indices must be >= 0 (got {min(int(r) for r in robots)})")
    index = jnp.asarray([int(r) for r in robots], jnp.uint32)
    return jax.vmap(jax.random.fold_in, in_axes=(None, 0))(jax.random.PRNGKey(seed), index)


def build(env: A1Env, rows: Sequence[Row], seed: int = 0) -> Batch:
    """The Batch of `rows` on `env` (its law, terrain grid and nominal model); keys from
    (seed, row.robot) alone (robot_keys)."""
    if not rows:
        raise ValueError("build: no rows")
    keys = robot_keys(seed, [r.robot for r in rows])
    params, axes = law_params(env, rows)  # checks the settings before the model is batched
    dists = dist_lib.stack([r.disturbance for r in rows])
    model, in_axes = dist_lib.batch_model(env.mjx_model, dists)
    return Batch(
        model=model,
        in_axes=in_axes,
        disturbance=dists,
        keys=keys,
        command=jnp.asarray([r.command for r in rows], jnp.float32),
        adapt=jnp.asarray([1.0 if r.adapt else 0.0 for r in rows], jnp.float32),
        params=params,
        axes=axes,
        tiles=jnp.asarray([env.tile(*r.tile) if r.tile else (0, 0) for r in rows], jnp.int32),
    )
