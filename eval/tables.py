"""The experiments' tables and CSVs: the results table of table.md, a CSV of rows or of mean traces."""

from __future__ import annotations

import numpy as np

from eval import io
from eval.conditions import DT


def csv_traces(groups, path, key):
    """A CSV of each group's mean trace `key` against time (one column per mode:condition)."""
    steps = groups[0].mean_trace[key].shape[0]
    header = ["t"] + [f"{g.mode}:{g.condition.name}" for g in groups]
    rows = np.column_stack([np.arange(steps) * DT] + [g.mean_trace[key] for g in groups])
    io.write_csv(path, header, rows.round(5).tolist())


def csv_rows(rows, path, extra=()):
    """A CSV of the results rows: condition, mode, value, robots, v_x and its CI, falls, tracking error, extra."""
    keys = ["condition", "mode", "value", "num_robots", "mean_vx", "fall_rate", "tracking_error"] + list(extra)
    header = keys[:5] + ["vx_lo", "vx_hi"] + keys[5:]
    io.write_csv(path, header, [[r[k] for k in keys[:5]] + [float(x) for x in r["vx_ci95"]] + [r[k] for k in keys[5:]]
                                for r in rows])


def fmt(x, digits=3):
    return "—" if x is None else f"{x:.{digits}f}"


def table(rows) -> list[str]:
    """The markdown results table of table.md: one line per (condition, mode)."""
    lines = ["| condition | mode | robots | mean v_x (m/s) [95% CI] | fall rate | time to fall (s) | tracking error (m/s) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['condition']} | {r['mode']} | {r['num_robots']} | {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, "
            f"{r['vx_ci95'][1]:.3f}] | {r['fall_rate']:.2f} | {fmt(r['time_to_fall'], 2)} | {r['tracking_error']:.3f} |"
        )
    return lines


# the names the experiments module had
_csv_traces, _csv_rows, _fmt = csv_traces, csv_rows, fmt
