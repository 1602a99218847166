"""Small helpers shared by the benchmark scripts: timing and JSON output."""

from __future__ import annotations

import json
import importlib.metadata
import os
import platform
import time
from pathlib import Path

import jax


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "?"


def device_info() -> dict:
    d = jax.devices()[0]
    return {
        "platform": d.platform,
        "device_kind": getattr(d, "device_kind", "?"),
        "device_count": jax.device_count(),
        "jax": jax.__version__,
        "mujoco": _version("mujoco"),
        "mujoco_mjx": _version("mujoco-mjx"),  # pip may resolve 3.x or 4.x: both are supported
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
    }


def timeit(fn, *args, repeats: int = 5):
    """(compile seconds, best seconds per call) of a jitted fn; blocks on its output."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best, out


def write_json(path: str | os.PathLike, payload: dict, echo: bool = True) -> None:
    """Print the payload (echo) and write it atomically (tmp file + rename)."""
    text = json.dumps(payload, indent=2)
    if echo:
        print(text)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
