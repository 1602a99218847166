"""Atomic writers for results: JSON, CSV, markdown (tmp file + os.replace, so a crash loses nothing)."""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path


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
