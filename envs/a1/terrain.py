"""Terrain as data: one heightfield of tiles for the whole batch, the critic's height scan, the curriculum.

The tile grid is legged_gym's (`legged_gym/utils/terrain.py`): rows are difficulty levels, columns
are terrain types, every tile is `tile_size` x `tile_size` m, and a flat border surrounds the
grid. Each robot lives on one tile (`state.info["tile"]` = (level, column), int32 [2]) and is
spawned at its centre; robots of a batch are separate simulations, so any number share a tile.

    world y ▲   column j (type)     tile (level i, column j): centre
            │  ┌─────┬─────┬──     (border + (i + 0.5) L,  border + (j + 0.5) L)
            │  ├─────┼─────┼──
            │  └─────┴─────┴──► x   level i (difficulty d = i / (levels - 1))

The grid is one array `Grid.heights` [ny, nx] (m, world z), point (iy, ix) at world
(ix * scale, iy * scale): MuJoCo's hfield layout (nrow = ny along y, ncol = nx along x). The
env's MJCF gets it as an `<hfield>` (`mj_model`), and the env samples the same numbers back from
the compiled model (`heights_of`), so physics and the height scan agree.

Tile types (difficulty d in [0, 1]; pyramids are centred on the tile with a flat platform, as
legged_gym's `pyramid_sloped_terrain` / `pyramid_stairs_terrain`, edges at height 0):
- "flat": zero height.
- "rough": uniform noise in [-a, a] on a 0.2 m lattice, bilinearly interpolated (legged_gym's
  random_uniform_terrain, downsampled_scale 0.2), a = ROUGH_AMPLITUDE * d (level 0 is flat).
- "slope_up" / "slope_down": slope (rise / run) 0.4 d (legged_gym); "up": the robot climbs as it
  walks out from the platform (a pit), "down": it descends (a hill).
- "stairs_up" / "stairs_down": steps STEP_WIDTH wide and 0.05 + 0.10 d high, so the hardest level
  is the paper's 0.15 m stairs (Fig. 9); "up": climbing outward from the platform.
- Fig. 22's terrains, FIG22: plane, lawn, sand, mound, cobbles, shrubs. These are *stand-ins*: in
  simulation each is a roughness (amplitude, lattice spacing) plus a friction coefficient; none
  models compliance (sand), vegetation (lawn, shrubs) or loose stones. Difficulty is ignored.

Terrain kinds (EnvConfig.terrain.kind) name the columns: see KINDS. "flat" is not a kind here: the
flat env keeps MuJoCo's plane and never pays for hfield collisions.

MJX notes (mujoco-mjx 3.17): the hfield replaces the plane geom "floor" (same name, contype 1,
conaffinity 0), so the geoms that touch the plane touch it: the foot spheres and the knee spheres
(EnvConfig.sim.knee_collision), and `model.foot_contact` still matches foot vs floor. MJX collides a sphere with the prisms of a sub-grid around it (2 x 2 cells here: the
foot's 0.04 m diameter is under one 0.05 m cell) and emits 4 contacts per foot (ncon = 16, not 4;
duplicates carry dist = 1, no force). MJX has no margin on hfield pairs: the floor and feet keep
margin 0. The calf between knee and foot and the thighs do not collide, so on stairs a shin can
pass through a step's nosing instead of catching on it (legged_gym's A1 collides calves and
thighs); the trunk's ground contact is the env's geometric check (EnvConfig.termination.trunk_contact_height
over the terrain under it), which ends the episode.

Sampling (the critic's height scan, foot / knee / base heights): MJX has no ray cast against
hfields, so `sample` interpolates the height array on the hfield's own triangles (two per cell,
as MuJoCo builds its prisms), i.e. it returns the simulated surface (tests/test_terrain.py checks
it against MuJoCo C's mj_ray). Plain bilinear interpolation agrees with it on flat ground, steps
and slope faces but not at the pyramids' diagonals: up to 37 mm at the stair corners, 7 mm on the
rough tiles (measured on the default grids).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from envs.a1 import constants as c

# legged_gym terrain figures (terrain.py / LeggedRobotCfg.terrain), A1's 0.15 m stairs (Fig. 9).
TILE_SIZE = 8.0  # m, terrain_length = terrain_width
LEVELS = 10  # num_rows
SCALE = 0.05  # m per hfield cell; legged_gym uses 0.1, a finer grid keeps stair risers steep
BORDER = 2.0  # m of flat ground around the grid (robots leave a tile only to be respawned)
PLATFORM = 3.0  # m, flat square at the centre of slope and stairs tiles
ROUGH_AMPLITUDE = 0.05  # m, noise half-range at d = 1 (legged_gym's +-0.05 m)
ROUGH_SPACING = 0.2  # m, noise lattice (legged_gym downsampled_scale)
MAX_SLOPE = 0.4  # rise / run at d = 1
STEP_WIDTH = 0.30  # m (legged_gym 0.31, rounded to the 0.05 m grid)
STEP_HEIGHT = (0.05, 0.15)  # m at d = 0 and d = 1; 0.15 m = Fig. 9
FIG9_STEP_HEIGHT = STEP_HEIGHT[1]
HFIELD_BASE = 1.0  # m, depth of the hfield's prisms below its lowest point


class Rough(NamedTuple):
    """A rough surface: noise half-range (m), lattice spacing (m), friction (0 = the model's)."""

    amplitude: float
    spacing: float
    friction: float


# Fig. 22's six terrains as simulation stand-ins (see the module docstring): roughness and
# friction chosen to rank as the paper's photos suggest, not measured.
FIG22 = {
    "plane": Rough(0.0, 0.2, 1.0),
    "lawn": Rough(0.01, 0.1, 0.6),  # short bumps, grass friction
    "sand": Rough(0.02, 0.5, 0.4),  # ripples, low friction (no compliance)
    "mound": Rough(0.08, 1.6, 0.8),  # long soil humps
    "cobbles": Rough(0.04, 0.15, 0.7),  # stone-sized bumps
    "shrubs": Rough(0.06, 0.25, 0.5),  # tall, dense bumps, low friction (no stems)
}
TYPES = ("flat", "rough", "slope_up", "slope_down", "stairs_up", "stairs_down") + tuple(FIG22)
KINDS = {
    "rough": ("rough",),
    "stairs": ("stairs_up",),
    "slope": ("slope_up", "slope_down"),
    # legged_gym / DreamWaQ training mix: rough, smooth slopes, stairs up and down.
    "mixed": ("rough", "slope_up", "slope_down", "stairs_up", "stairs_down"),
    # The same types with two columns each of stairs up and down (57% stairs): legged_gym's A1
    # rough mix gives 60% of its columns to stairs (35% up, 25% down). A type's repeated columns
    # are identical tiles; `Grid.tile` names the first.
    "mixed_stairs": ("rough", "slope_up", "slope_down", "stairs_up", "stairs_down", "stairs_up", "stairs_down"),
    "fig22": tuple(FIG22),
}


@dataclasses.dataclass(frozen=True, eq=False)
class Grid:
    """The tile grid as numpy data (built once by `make_grid`, never traced)."""

    heights: np.ndarray  # [ny, nx] float32 world z; point (iy, ix) at (ix * scale, iy * scale)
    scale: float  # m per cell
    tile_size: float  # m
    border: float  # m
    types: tuple[str, ...]  # [cols] tile type of each column
    levels: int  # rows of difficulty
    friction: np.ndarray  # [levels, cols] float32 tile friction; 0 = keep the model's

    @property
    def cols(self) -> int:
        return len(self.types)

    def centres(self) -> np.ndarray:
        """Tile centres [levels, cols, 2] (world x, y)."""
        i, j = np.meshgrid(np.arange(self.levels), np.arange(self.cols), indexing="ij")
        return np.stack([self.border + (i + 0.5) * self.tile_size, self.border + (j + 0.5) * self.tile_size], -1)

    def tile(self, type_name: str, level: int = -1) -> np.ndarray:
        """The (level, column) int32 [2] of the first column of `type_name`; level -1: hardest."""
        if type_name not in self.types:
            raise ValueError(f"tile type {type_name!r} is not in this grid's columns {self.types}")
        if not -self.levels <= level < self.levels:
            raise ValueError(f"level={level}: this grid has {self.levels} levels")
        return np.array([level % self.levels, self.types.index(type_name)], np.int32)


# ---- tile generators (numpy): local coordinates u, v [m, m] from the tile centre -------------


def _edge_distance(u, v, size):
    """Distance in from the tile's square edge: 0 on the edge, size / 2 at the centre."""
    return size / 2 - np.maximum(np.abs(u), np.abs(v))


def _rough(u, v, size, rough: Rough, rng):
    if rough.amplitude == 0:
        return np.zeros_like(u)
    n = int(np.ceil(size / rough.spacing)) + 2
    lattice = rng.uniform(-rough.amplitude, rough.amplitude, (n, n))
    fx, fy = (u + size / 2) / rough.spacing, (v + size / 2) / rough.spacing
    ix, iy = np.clip(np.floor(fx).astype(int), 0, n - 2), np.clip(np.floor(fy).astype(int), 0, n - 2)
    tx, ty = fx - ix, fy - iy
    return ((1 - ty) * ((1 - tx) * lattice[iy, ix] + tx * lattice[iy, ix + 1])
            + ty * ((1 - tx) * lattice[iy + 1, ix] + tx * lattice[iy + 1, ix + 1]))


def step_height(difficulty: float) -> float:
    """Stair step height (m) at difficulty d: 0.05 + 0.10 d; 0.15 m at d = 1 (Fig. 9)."""
    return STEP_HEIGHT[0] + (STEP_HEIGHT[1] - STEP_HEIGHT[0]) * difficulty


def tile_heights(type_name: str, difficulty: float, u, v, size: float, rng) -> np.ndarray:
    """Heights of one tile at local points u, v (m from its centre), edges at 0 for pyramids."""
    edge = _edge_distance(u, v, size)
    platform_edge = size / 2 - min(PLATFORM, size / 2) / 2  # edge distance where the platform starts
    if type_name == "flat":
        return np.zeros_like(u)
    if type_name == "rough":
        return _rough(u, v, size, Rough(ROUGH_AMPLITUDE * difficulty, ROUGH_SPACING, 0.0), rng)
    if type_name in FIG22:
        return _rough(u, v, size, FIG22[type_name], rng)
    if type_name.startswith("slope"):
        h = MAX_SLOPE * difficulty * np.minimum(edge, platform_edge)
    elif type_name.startswith("stairs"):
        steps = np.minimum(np.floor(edge / STEP_WIDTH + 1e-6), np.floor(platform_edge / STEP_WIDTH + 1e-6))
        h = step_height(difficulty) * steps
    else:
        raise ValueError(f"unknown tile type {type_name!r}; known: {TYPES}")
    return -h if type_name.endswith("_up") else h


def make_grid(kind: str, levels: int = LEVELS, tile_size: float = TILE_SIZE, scale: float = SCALE,
              seed: int = 0, border: float = BORDER) -> Grid:
    """The tile grid of a terrain kind (KINDS): `levels` rows by len(KINDS[kind]) columns."""
    if kind not in KINDS:
        raise ValueError(f"terrain kind {kind!r}: must be one of {tuple(KINDS)}")
    types = KINDS[kind]
    n, nb = int(round(tile_size / scale)), int(round(border / scale))
    nx, ny = levels * n + 2 * nb + 1, len(types) * n + 2 * nb + 1
    heights = np.zeros((ny, nx), np.float64)
    friction = np.zeros((levels, len(types)), np.float32)
    local = np.arange(n) * scale - tile_size / 2  # [n] point offsets from the centre, -L/2 .. L/2 - scale
    u, v = np.meshgrid(local, local)  # [n, n]: v along rows (y), u along columns (x)
    rng = np.random.default_rng(seed)
    for i in range(levels):
        d = i / (levels - 1) if levels > 1 else 1.0
        for j, t in enumerate(types):
            rows, cols = slice(nb + j * n, nb + (j + 1) * n), slice(nb + i * n, nb + (i + 1) * n)
            heights[rows, cols] = tile_heights(t, d, u, v, tile_size, rng)
            friction[i, j] = FIG22[t].friction if t in FIG22 else 0.0
    return Grid(heights.astype(np.float32), scale, tile_size, border, types, levels, friction)


# ---- the MJCF hfield ------------------------------------------------------------------------


def mj_model(grid: Grid, xml_path=None) -> mujoco.MjModel:
    """The A1 MJCF with its plane "floor" replaced by an hfield of `grid` (MjSpec, at load time).

    hfield: nrow = ny, ncol = nx, size = (half-extents x, y; elevation range; base depth); the
    geom sits at (size_x, size_y, z_min), so hfield point (iy, ix) lies at (ix scale, iy scale,
    z_min + data * range). MuJoCo's hfield data are in [0, 1]: written after compiling.
    """
    spec = mujoco.MjSpec.from_file(str(xml_path or c.xml_path()))
    ny, nx = grid.heights.shape
    zmin, zmax = float(grid.heights.min()), float(grid.heights.max())
    zrange = zmax - zmin if zmax > zmin else 1.0
    size = [grid.scale * (nx - 1) / 2, grid.scale * (ny - 1) / 2, zrange, HFIELD_BASE]
    hfield = spec.add_hfield()
    hfield.name, hfield.nrow, hfield.ncol, hfield.size = "terrain", ny, nx, size
    hfield.userdata = np.zeros(nx * ny, np.float32)  # placeholder, overwritten below
    floor = spec.geom(c.FLOOR_GEOM)
    floor.type, floor.hfieldname = mujoco.mjtGeom.mjGEOM_HFIELD, "terrain"
    floor.pos, floor.margin, floor.gap = [size[0], size[1], zmin], 0.0, 0.0
    model = spec.compile()
    model.hfield_data[:] = ((grid.heights.astype(np.float64) - zmin) / zrange).ravel()
    return model


def heights_of(mjx_model, floor_geom: int) -> jax.Array:
    """The terrain heights [ny, nx] exactly as the model's hfield holds them (z_min + data * range)."""
    ny, nx = int(mjx_model.hfield_nrow[0]), int(mjx_model.hfield_ncol[0])
    data = jnp.asarray(mjx_model.hfield_data).reshape(ny, nx)
    return mjx_model.geom_pos[floor_geom, 2] + data * mjx_model.hfield_size[0, 2]


# ---- pure JAX: sampling, tiles, curriculum --------------------------------------------------


def sample(heights: jax.Array, scale: float, xy: jax.Array) -> jax.Array:
    """Terrain height at world points xy [..., 2] from heights [ny, nx] -> [...].

    Linear on the two triangles of each cell that MuJoCo / MJX build the hfield from (diagonal
    from (ix, iy) to (ix + 1, iy + 1)), so it is the simulated surface itself (bilinear
    interpolation would differ by up to a quarter of a step at the stair pyramids' corners).
    Outside the grid: the nearest edge point's height (the flat border's 0).
    """
    ny, nx = heights.shape
    fx = jnp.clip(xy[..., 0] / scale, 0.0, nx - 1.0)
    fy = jnp.clip(xy[..., 1] / scale, 0.0, ny - 1.0)
    ix = jnp.clip(jnp.floor(fx).astype(jnp.int32), 0, nx - 2)
    iy = jnp.clip(jnp.floor(fy).astype(jnp.int32), 0, ny - 2)
    tx, ty = fx - ix, fy - iy
    h00, h01 = heights[iy, ix], heights[iy, ix + 1]  # h01: one cell along x
    h10, h11 = heights[iy + 1, ix], heights[iy + 1, ix + 1]  # h10: one cell along y
    lower = h00 + tx * (h01 - h00) + ty * (h11 - h01)  # triangle (0,0) (1,0) (1,1): tx >= ty
    upper = h00 + ty * (h10 - h00) + tx * (h11 - h10)  # triangle (0,0) (0,1) (1,1): ty > tx
    return jnp.where(tx >= ty, lower, upper)


def scan_points(base_xy: jax.Array, yaw: jax.Array, scan_x, scan_y) -> jax.Array:
    """World xy [len(scan_x) * len(scan_y), 2] of the scan grid in the base's yaw frame.

    Point k = (scan_x[k // len(scan_y)], scan_y[k % len(scan_y)]) (x-major, legged_gym's order).
    """
    gx, gy = jnp.meshgrid(jnp.asarray(scan_x, jnp.float32), jnp.asarray(scan_y, jnp.float32), indexing="ij")
    local = jnp.stack([gx.ravel(), gy.ravel()], -1)  # [K, 2]
    cos, sin = jnp.cos(yaw), jnp.sin(yaw)
    rot = jnp.array([[cos, -sin], [sin, cos]])
    return base_xy + local @ rot.T


def sample_tile(key: jax.Array, levels: int, cols: int, max_level: Optional[int] = None) -> jax.Array:
    """A random (level, column) int32 [2]; level in [0, max_level] (default: any)."""
    k_level, k_col = jax.random.split(key)
    top = levels - 1 if max_level is None else min(max_level, levels - 1)
    level = jax.random.randint(k_level, (), 0, top + 1)
    return jnp.stack([level, jax.random.randint(k_col, (), 0, cols)]).astype(jnp.int32)


def curriculum_level(level, distance, command_xy, key, *, tile_size: float, episode_s: float, levels: int):
    """legged_gym's terrain curriculum (`_update_terrain_curriculum`), at an episode's end.

    Up one level when the robot ended more than half a tile from its spawn point (walked off
    its tile); down one when it ended closer than half the distance its command asked for over a
    full episode (|command_xy| episode_s / 2); a robot promoted past the hardest level goes to a
    random level (legged_gym), and level 0 is the floor. level, distance [], command_xy [2].
    """
    up = distance > tile_size / 2
    down = (distance < jnp.linalg.norm(command_xy) * episode_s * 0.5) & ~up
    new = level + up.astype(jnp.int32) - down.astype(jnp.int32)
    return jnp.where(new >= levels, jax.random.randint(key, (), 0, levels), jnp.maximum(new, 0)).astype(jnp.int32)


def with_friction(mjx_model, mu: jax.Array):
    """The model with every geom's sliding friction set to mu [] where mu > 0 (a tile's friction).

    Overrides Table II's friction sample: MuJoCo takes the larger of the two geoms' coefficients,
    so the floor alone could only raise it.
    """
    fric = mjx_model.geom_friction
    return mjx_model.replace(geom_friction=fric.at[:, 0].set(jnp.where(mu > 0, mu, fric[:, 0])))
