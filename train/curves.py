"""Learning-curve plot of a training run: `python -m train.curves RUN_DIR [--out PNG]`.

Reads RUN_DIR/metrics.jsonl (written by `python -m train`; on a resumed run the later row of an
iteration wins) and plots, against env steps: the episode reward, vx at the (0.5, 0, 0) command
and the fall rate of the walking check (train/evaluate.py), and the CENet's KL per latent
dimension and v̂'s explained variance.
"""

from __future__ import annotations

import json
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PANELS = (
    ("episode/reward", "episode reward"),
    ("walk/vx05/vx", "vx at cmd 0.5 m/s"),
    ("walk/vx05/fall", "fall rate at cmd 0.5"),
    ("cenet/kl_per_dim", "CENet KL / latent dim (nats)"),
    ("cenet/velocity_r2", "v̂ explained variance"),
)
# plotted too when the run logged it (terrain runs with the curriculum)
TERRAIN_PANEL = ("terrain/level", "terrain curriculum: mean level")


def read_rows(run_dir: str | pathlib.Path) -> list[dict]:
    """metrics.jsonl rows, one per iteration (the last written), ordered by iteration."""
    path = pathlib.Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: is {run_dir} a `python -m train` output folder?")
    rows = {}
    for line in path.read_text().splitlines():
        if line.strip():
            row = json.loads(line)
            rows[row.get("iteration", row["env_steps"])] = row
    return [rows[k] for k in sorted(rows)]


def panels_of(rows: list[dict]) -> tuple[tuple[str, str], ...]:
    """PANELS, and the terrain level when a row has it (flat runs log 0: left out)."""
    terrain = any(r.get(TERRAIN_PANEL[0], 0.0) for r in rows)
    return PANELS + ((TERRAIN_PANEL,) if terrain else ())


def plot(rows: list[dict], out: str | pathlib.Path, title: str = "") -> None:
    panels = panels_of(rows)
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2))
    for ax, (key, label) in zip(axes, panels):
        pts = [(r["env_steps"] / 1e6, r[key]) for r in rows if key in r]
        if pts:
            x, y = zip(*pts)
            ax.plot(x, y, marker="." if len(pts) < 40 else None)
        if key == "walk/vx05/vx":
            ax.axhline(0.5, color="grey", lw=0.8, ls="--")
        ax.set_xlabel("env steps (M)")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0].startswith("-"):
        print("usage: python -m train.curves RUN_DIR [--out PNG]", file=sys.stderr)
        return 2
    run_dir = argv[0]
    out = argv[argv.index("--out") + 1] if "--out" in argv else str(pathlib.Path(run_dir) / "learning_curve.png")
    try:
        rows = read_rows(run_dir)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    plot(rows, out, title=str(run_dir))
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
