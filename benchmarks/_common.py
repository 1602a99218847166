"""Small helpers shared by the benchmark scripts: timing and JSON output."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import jax

from eval.io import device_info  # noqa: F401  (the benchmarks' JSON "device")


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
