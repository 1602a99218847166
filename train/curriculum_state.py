"""The terrain curriculum's per-robot tiles across checkpoints and --resume.

legged_gym keeps each robot's terrain level only in memory: a restarted run draws the levels anew
from [0, max_init_terrain_level] and spends its first episodes climbing back (in our 256-robot
CPU chain 120 iterations for the mean level, 360 for stairs_up: benchmarks/RESULTS.md). Here
the tiles (level, column) [num_envs, 2] of the env state go into the checkpoint's JSON under
"curriculum", with the grid they index, and --resume starts every robot on its saved tile:

    meta["curriculum"] = {"types": [...], "levels": L, "tiles": [[level, column], ...]}

The tiles are used only when the resumed env's grid has the same column types and levels; with
another number of robots (a CPU chain resumed on the GPU at 4096 envs) they are resampled with
replacement, which keeps the joint distribution of levels and types. A checkpoint without the
entry (older ones, flat ground) resumes as before: levels drawn anew.
"""

from __future__ import annotations

from typing import Any, Optional

import jax
import numpy as np

META_KEY = "curriculum"


def grid_of(env: Any) -> Optional[dict]:
    """{"types": [...], "levels": L} of a batched env whose robots move over a terrain grid by
    the curriculum (EnvConfig.terrain.curriculum), else None."""
    base = getattr(env, "unwrapped", env)
    grid = getattr(base, "terrain", None)
    if not getattr(getattr(getattr(base, "config", None), "terrain", None), "curriculum", False) or not hasattr(grid, "types"):
        return None
    return {"types": list(grid.types), "levels": int(grid.levels)}


def snapshot(grid: dict, env_state: Any) -> dict:
    """The meta entry: `grid` plus the env state's info["tile"] [B, 2] as nested lists."""
    tiles = np.asarray(jax.device_get(env_state.info["tile"]), np.int64).reshape(-1, 2)
    return {**grid, "tiles": tiles.tolist()}


def restore_tiles(entry: Optional[dict], grid: Optional[dict], num_envs: int,
                  seed: int = 0) -> tuple[Optional[np.ndarray], str]:
    """(tiles int32 [num_envs, 2] or None, a one-line note on what was done).

    Args:
      entry: the checkpoint's meta["curriculum"] (None: an older or flat-ground checkpoint).
      grid: this run's `grid_of(env)` (None: no curriculum in this run).
      num_envs: robots of this run; other counts are resampled with replacement.
      seed: seeds that resampling.
    """
    if grid is None:
        return None, ""
    if not entry:
        return None, "terrain levels drawn anew: the checkpoint holds no curriculum tiles"
    if entry.get("types") != grid["types"] or entry.get("levels") != grid["levels"]:
        return None, ("terrain levels drawn anew: the checkpoint's grid "
                      f"({entry.get('levels')} levels of {entry.get('types')}) is not this run's "
                      f"({grid['levels']} levels of {grid['types']})")
    tiles = np.asarray(entry.get("tiles", []), np.int64).reshape(-1, 2)
    bad = (tiles < 0) | (tiles >= np.array([grid["levels"], len(grid["types"])]))
    if len(tiles) == 0 or bad.any():
        return None, "terrain levels drawn anew: the checkpoint's curriculum tiles are out of range"
    how = "kept"
    if len(tiles) != num_envs:
        pick = np.random.default_rng(seed).integers(0, len(tiles), num_envs)
        tiles, how = tiles[pick], f"resampled from {len(tiles)} robots"
    note = f"terrain levels of {num_envs} robots {how}: mean level {tiles[:, 0].mean():.2f}"
    return tiles.astype(np.int32), note
