"""`python -m eval --experiment plant`: PD vs RL2AC on the toy plant of eval/plant.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from eval import io, plant, plots


def run_demo(args) -> dict:
    plt = plots.plt
    out = Path(args.out) / "plant"
    seconds = args.seconds if args.seconds is not None else 5.0
    rng = np.random.default_rng(args.seed)
    d = rng.uniform(-5.0, 5.0, size=(64, 3))  # Nm, per joint
    rows, table = [], ["| variant | mode | steady error hip / thigh / calf (rad, mean over 64) |", "|---|---|---|"]
    traces = {}
    for variant in ("diagonal", "full"):
        res = plant.run(d, seconds=seconds, variant=variant)
        traces[variant] = res
        for mode in ("baseline", "proposed"):
            e = res[mode]["steady_err"].mean(0)
            rows.append({"condition": f"plant_{variant}", "mode": mode, "num_robots": len(d), "steady_err": e.tolist()})
            table.append(f"| {variant} | {mode} | {' / '.join(f'{x:.4f}' for x in e)} |")
    io.write_json(out / "results.json", {"experiment": "plant", "rows": rows,
                                                  "settings": {"seconds": seconds, "device": io.device_info()}})
    t = np.arange(traces["diagonal"]["baseline"]["err"].shape[1]) * 1e-3
    cols = [(v, m, j) for v in traces for m in ("baseline", "proposed") for j in range(3)]
    io.write_csv(out / "plant_errors.csv", ["t"] + [f"{v}_{m}_joint{j}" for v, m, j in cols],
                 np.column_stack([t] + [traces[v][m]["err"][0, :, j] for v, m, j in cols]).round(6).tolist())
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
    plt.close(fig)
    md = "\n".join(table) + "\n"
    io.write_text(out / "table.md", md)
    print(md)
    print(f"wrote {out}/results.json, plant_errors.csv, plant.png, table.md")
    return {"experiment": "plant", "rows": rows}
