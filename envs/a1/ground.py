"""The ground under the robots: one interface for the flat plane and a terrain grid.

A1Env asks its ground for the height under points, the robot's tile and spawn point at reset, a
tile's friction and whether a robot has left its tile. `Flat` answers with the plane (height 0,
no tiles: every robot on tile (0, 0)); `Tiled` with a terrain grid's hfield (envs/a1/terrain.py:
the grid's numpy data and the pure-JAX sampling, tiles and curriculum). Both are built once per
env, outside any trace; their methods are pure JAX.

EnvConfig.terrain.kind: "flat" keeps MuJoCo's plane. Any other kind builds one heightfield of legged_gym-
style tiles (rows = difficulty levels, columns = types) for the whole batch; each robot is on one
tile, `info["tile"]` = (level, column) int32 [2], chosen at reset (random, from [0,
curriculum_init_level] with the curriculum, or passed as `tile=` to `reset_with` / `VmapEnv.reset`;
`A1Env.tile("stairs_up", -1)` names one) and kept across auto-resets unless the curriculum moves it.
The robot spawns at its tile's centre. A robot whose base leaves its tile's square ends its episode
as a truncation (done = 1, `info["truncation"] = 1`, `info["off_tile"] = 1`, not a fall) and is
respawned at its tile's centre by the auto-reset (with auto_reset=False it walks on and the flag
counts it). With EnvConfig.terrain.curriculum the level moves at each episode end by legged_gym's rule
(`terrain.curriculum_level`). Metrics "off_tile" and "terrain_level" (legged_gym logs the mean
level) are 0 on flat ground.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from envs.a1 import constants as c
from envs.a1 import model as a1_model
from envs.a1 import terrain as terrain_lib


def make(kind: str, levels: int, tile_size: float, scale: float, seed: int):
    """The ground of EnvConfig.terrain.kind `kind` ("flat" or a terrain_lib.KINDS grid)."""
    if kind == "flat":
        return Flat()
    return Tiled(terrain_lib.make_grid(kind, levels, tile_size, scale, seed))


class Flat:
    """The plane: 4 sphere-plane contacts, height 0 everywhere, no tiles."""

    grid = None  # no terrain_lib.Grid
    heights = None  # no hfield
    types: tuple = ()  # no tile columns

    def mj_model(self) -> mujoco.MjModel:
        return a1_model.load_mj_model()

    def bind(self, mj_model, mjx_model, ids, home_qpos) -> None:
        """Nothing to read from the compiled model."""

    def height(self, xy: jax.Array) -> jax.Array:
        """Ground height at world points xy [..., 2] -> [...]: 0."""
        return jnp.zeros(xy.shape[:-1])

    def height_scan(self, qpos: jax.Array, scan_x, scan_y) -> jax.Array:
        """The critic's height scan [len(scan_x) * len(scan_y)]: 0."""
        return jnp.zeros(len(scan_x) * len(scan_y))

    def base_height(self, qpos: jax.Array, scan_x, scan_y) -> jax.Array:
        """Trunk origin above the plane []: qpos z."""
        return qpos[2] - self.height(qpos[:2])

    def tile(self, type_name: str, level: int = -1) -> np.ndarray:
        raise ValueError("EnvConfig.terrain.kind='flat' has no tiles")

    def sample_tile(self, key: jax.Array, max_level: Optional[int]) -> jax.Array:
        """Every robot stands on tile (0, 0)."""
        return jnp.zeros(2, jnp.int32)

    def spawn(self, qpos: jax.Array, tile: jax.Array, yaw: jax.Array) -> jax.Array:
        """The reset pose as it is (at the origin)."""
        return qpos

    def stairs(self, tile: jax.Array) -> Optional[jax.Array]:
        """Whether the tile is on a stairs column: none here."""
        return None

    def with_friction(self, mjx_model, tile: jax.Array):
        return mjx_model

    def left_tile(self, qpos: jax.Array, tile: jax.Array, fell: jax.Array):
        """(off_tile [] bool, from_spawn [2] or None): a plane has no tile to leave."""
        return jnp.bool_(False), None


class Tiled:
    """A terrain grid in one hfield (terrain_lib.make_grid): tiles of rough ground, slopes and
    stairs in rows of difficulty, each robot spawned at its tile's centre."""

    def __init__(self, grid: terrain_lib.Grid):
        self.grid = grid
        self.types = grid.types

    def mj_model(self) -> mujoco.MjModel:
        return terrain_lib.mj_model(self.grid)

    def bind(self, mj_model, mjx_model, ids, home_qpos) -> None:
        """Read the compiled model: the hfield's heights (the env samples the hfield's own numbers:
        physics and h_t agree), the tile centres and frictions, and the home pose's feet."""
        self.heights = terrain_lib.heights_of(mjx_model, ids.floor_geom)  # [ny, nx]
        self.centres = jnp.asarray(self.grid.centres(), jnp.float32)  # [levels, cols, 2]
        fric = self.grid.friction
        self.friction = jnp.asarray(fric) if np.any(fric > 0) else None  # [levels, cols]
        home = mujoco.MjData(mj_model)
        mujoco.mj_resetDataKeyframe(mj_model, home, mj_model.key(c.HOME_KEYFRAME).id)
        mujoco.mj_kinematics(mj_model, home)
        self.home_feet = jnp.asarray(home.geom_xpos[ids.foot_geoms, :2] - home.qpos[:2], jnp.float32)  # [4, 2]
        self.home_z = home_qpos[2]

    def height(self, xy: jax.Array) -> jax.Array:
        """Terrain height at world points xy [..., 2] -> [...] (the hfield surface)."""
        return terrain_lib.sample(self.heights, self.grid.scale, xy)

    def height_scan(self, qpos: jax.Array, scan_x, scan_y) -> jax.Array:
        """Heights at the scan points around the base, in its yaw frame, relative to the ground
        under the base origin [len(scan_x) * len(scan_y)]."""
        points = terrain_lib.scan_points(qpos[:2], a1_model.yaw(qpos[3:7]), scan_x, scan_y)
        return self.height(points) - self.height(qpos[:2])

    def base_height(self, qpos: jax.Array, scan_x, scan_y) -> jax.Array:
        """legged_gym's root z minus the mean of the scanned heights (smooth across stair risers,
        where the point under the base jumps by a step height)."""
        height = qpos[2] - self.height(qpos[:2])
        return height - jnp.mean(self.height_scan(qpos, scan_x, scan_y))

    def tile(self, type_name: str, level: int = -1) -> np.ndarray:
        return self.grid.tile(type_name, level)

    def sample_tile(self, key: jax.Array, max_level: Optional[int]) -> jax.Array:
        """A random (level, column) [2], the level at most max_level (None: any)."""
        return terrain_lib.sample_tile(key, self.grid.levels, self.grid.cols, max_level)

    def spawn(self, qpos: jax.Array, tile: jax.Array, yaw: jax.Array) -> jax.Array:
        """qpos with the base at the tile's centre, the lowest foot on the highest ground under a foot."""
        xy = self.centres[tile[0], tile[1]]
        cos, sin = jnp.cos(yaw), jnp.sin(yaw)
        feet = xy + self.home_feet @ jnp.array([[cos, -sin], [sin, cos]]).T  # [4, 2]
        return qpos.at[0:3].set(jnp.concatenate([xy, (self.home_z + jnp.max(self.height(feet)))[None]]))

    def stairs(self, tile: jax.Array) -> jax.Array:
        """Whether the tile's column is stairs (up or down) []."""
        return jnp.array([t.startswith("stairs") for t in self.types])[tile[1]]

    def with_friction(self, mjx_model, tile: jax.Array):
        """The model with the tile's friction where the grid sets one (Fig. 22's tiles)."""
        if self.friction is None:
            return mjx_model
        return terrain_lib.with_friction(mjx_model, self.friction[tile[0], tile[1]])

    def left_tile(self, qpos: jax.Array, tile: jax.Array, fell: jax.Array):
        """(off_tile [], from_spawn [2]): the base left its tile's square without falling, a
        truncation (the auto-reset respawns it on its tile)."""
        from_spawn = qpos[:2] - self.centres[tile[0], tile[1]]
        return jnp.any(jnp.abs(from_spawn) > self.grid.tile_size / 2) & ~fell, from_spawn
