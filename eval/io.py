"""Atomic writers for results: JSON, CSV, markdown (tmp file + os.replace, so a crash loses nothing)."""

from __future__ import annotations

import csv
import importlib.metadata
import io
import json
import os
import platform
from pathlib import Path


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "?"


def device_info() -> dict:
    """The machine a result was measured on: JAX's first device, the versions that matter."""
    import jax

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


def host_info() -> dict:
    """The machine of a result that runs without JAX (native MuJoCo, numpy): platform "cpu" and
    the versions that matter, in device_info's keys."""
    return {
        "platform": "cpu",
        "device_kind": platform.processor() or platform.machine(),
        "device_count": 1,
        "jax": None,
        "mujoco": _version("mujoco"),
        "mujoco_mjx": None,
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
    }


def device_label(info: dict) -> str:
    """'NVIDIA H200 (gpu, jax 0.11.2, mujoco-mjx 3.17.0)' or 'CPU, 2 cores (jax 0.10.2, mujoco-mjx
    4.2.0)': the card line of a table.md."""
    n = info.get("device_count", 1)
    versions = f"jax {info.get('jax')}, mujoco-mjx {info.get('mujoco_mjx')}"
    if info.get("platform") == "cpu":
        return f"CPU, {info.get('cpu_count')} cores ({versions})"
    return (f"{n} x " if n > 1 else "") + f"{info.get('device_kind', '?')} ({info.get('platform')}, {versions})"


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_json(path, payload: dict) -> None:
    _atomic_write(Path(path), json.dumps(payload, indent=2, default=float))


def write_csv(path, header: list[str], rows: list[list]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    _atomic_write(Path(path), buf.getvalue())


def write_text(path, text: str) -> None:
    _atomic_write(Path(path), text)


def save_figure(fig, path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    os.replace(tmp, path)
