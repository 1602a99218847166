"""JAX's persistent compilation cache, on by default for the command-line tools.

`python -m train` and `python -m eval` compile programs that take up to a minute each on a GPU
(the training iteration, the walking check, a sweep's batch). With the cache, a second process
that builds the same programs (a `--resume`, a rerun, the next sweep at the same robot count)
loads them from disk instead.

Where the cache goes, first match wins:
  $JAX_COMPILATION_CACHE_DIR (JAX's own variable), or a directory the caller already set;
  $RL2AC_JAX_CACHE, a path, or `off` for no cache (for timings that must compile from cold);
  $XDG_CACHE_HOME/rl2ac_jax/xla, by default ~/.cache/rl2ac_jax/xla.
Where the filelock package is installed (JAX evicts only under its lock), the folder is capped at
MAX_BYTES (4 GiB; the least recently used programs go first) unless jax_compilation_cache_max_size
is set otherwise; without it the folder grows. Delete the folder to clear it.
"""

from __future__ import annotations

import importlib.util
import os
from typing import Optional

import jax

ENV_VAR = "RL2AC_JAX_CACHE"
OFF = ("0", "off", "none", "false", "no")
MAX_BYTES = 4 << 30  # an MJX training or sweep program takes tens of MB


def default_dir() -> str:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "rl2ac_jax", "xla")


def enable() -> Optional[str]:
    """Turns the cache on unless it is already set or turned off; returns its folder (None: off).

    Call it before the first compile: JAX fixes the cache when it first compiles.
    """
    current = jax.config.jax_compilation_cache_dir
    if current:
        return current
    value = os.environ.get(ENV_VAR, "").strip()
    if value.lower() in OFF:
        return None
    path = os.path.expanduser(value) if value else default_dir()
    jax.config.update("jax_compilation_cache_dir", path)
    if jax.config.jax_compilation_cache_max_size == -1 and importlib.util.find_spec("filelock"):
        jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return path
