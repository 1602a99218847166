"""Small helpers shared by the benchmark scripts: timing, fresh-process probes and JSON output."""

from __future__ import annotations

import json
import os
import subprocess
import sys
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


def run_probe(code: str, argv: list[str], xla_flags: str, timeout: int, **env: str) -> dict:
    """Runs `code` in a fresh Python (this checkout on its path, XLA_FLAGS set, `env` on top) and
    returns the JSON of its last stdout line; a failed probe is a one-line SystemExit."""
    environ = {**os.environ, **env, "XLA_FLAGS": xla_flags,
               "PYTHONPATH": os.getcwd() + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, "-c", code, *argv], env=environ, capture_output=True, text=True,
                          timeout=timeout)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"error: the probe failed under XLA_FLAGS={xla_flags!r}: {last}")
    return json.loads(proc.stdout.strip().splitlines()[-1])
