"""The registry of named experiments that `python -m eval` runs."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

import numpy as np

from eval import io


@dataclasses.dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    run: Callable


def _plant(args) -> dict:
    """Toy plant (eval/plant.py): PD vs RL2AC over a batch of random disturbances."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eval import plant

    out = Path(args.out) / "plant"
    rng = np.random.default_rng(0)
    d = rng.uniform(-5.0, 5.0, size=(64, 3))  # Nm, per joint
    rows, table = [], ["| variant | mode | steady error hip / thigh / calf (rad, mean over 64) |", "|---|---|---|"]
    traces = {}
    for variant in ("diagonal", "full"):
        res = plant.run(d, seconds=args.seconds, variant=variant)
        traces[variant] = res
        for mode in ("baseline", "proposed"):
            e = res[mode]["steady_err"].mean(0)
            rows.append({"condition": f"plant_{variant}", "mode": mode, "num_robots": len(d), "steady_err": e.tolist()})
            table.append(f"| {variant} | {mode} | {' / '.join(f'{x:.4f}' for x in e)} |")
    io.write_json(out / "results.json", {"experiment": "plant", "rows": rows, "settings": {"seconds": args.seconds}})
    t = np.arange(traces["diagonal"]["baseline"]["err"].shape[1]) * 1e-3
    io.write_csv(out / "plant_errors.csv", ["t"] + [f"{v}_{m}_joint{j}" for v in traces for m in ("baseline", "proposed") for j in range(3)],
                 np.column_stack([t] + [traces[v][m]["err"][0, :, j] for v in traces for m in ("baseline", "proposed") for j in range(3)]).tolist())
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.2), sharex=True)
    for j, name in enumerate(("hip", "thigh", "calf")):
        axes[j].plot(t, traces["diagonal"]["baseline"]["err"][0, :, j], label="baseline (PD)")
        axes[j].plot(t, traces["diagonal"]["proposed"]["err"][0, :, j], label="proposed (RL2AC, diagonal)")
        axes[j].plot(t, traces["full"]["proposed"]["err"][0, :, j], "--", label="proposed (RL2AC, full)")
        axes[j].set_title(f"{name}: q - q_r, d = {d[0, j]:+.2f} Nm")
        axes[j].set_xlabel("t (s)")
    axes[0].set_ylabel("rad")
    axes[0].legend(fontsize=8)
    io.save_figure(fig, out / "plant.png")
    md = "\n".join(table) + "\n"
    io.write_text(out / "table.md", md)
    print(md)
    print(f"wrote {out}/results.json, plant_errors.csv, plant.png, table.md")
    return {"rows": rows}


REGISTRY: dict[str, Experiment] = {
    "plant": Experiment("plant", "Controller on a toy disturbed plant (no robot, no policy)", _plant),
}
