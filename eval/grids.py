"""The grid studies: gain_sweep (κ × λ0 × k0 × Γ0 start) and leakage_sweep (κ × λ0 × k0 × σ).

Each disturbance runs PD once ("NAME|pd") and RL2AC on its grid (`GAIN_GRID`, `LEAK_GRID`:
{axis: values}), one grid Condition (eval/sweeps.py, its points eval/grid_axes.py); the reports
take each disturbance's metrics with the grid's axes (grid_axes.grid_metrics) and score each
setting by its mean tracking error over the disturbances. A new axis is one more entry in the
grid's dict: a field of RL2AC's settings (rl2ac_jax/controller.py Params), which every point then
sets; the reports' tables name it, and their heatmaps draw one map per point of the axes they do
not span.
"""

from __future__ import annotations

import itertools

import numpy as np

from eval import plots, tables
from eval.conditions import (FAST_START, GAIN_DISTURBANCES, GRID_K0, GRID_K0_LEAK, GRID_KAPPA,  # noqa: F401
                             GRID_KAPPA_LEAK, GRID_LAMBDA0, GRID_LAMBDA0_LEAK, GRID_SIGMA, GRID_START,
                             LEAK_DISTURBANCES, GridPoint, base_name, gamma0)
from eval.grid_axes import grid_groups, grid_metrics
from eval.sweeps import Condition

# {axis: values}, the first axis slowest. "start" sets Γ0 from k0 (gamma0()); any other axis is a
# field of RL2AC's settings.
GAIN_GRID = {"kappa": GRID_KAPPA, "lambda0": GRID_LAMBDA0, "k0": GRID_K0, "start": GRID_START}
LEAK_GRID = {"kappa": GRID_KAPPA_LEAK, "lambda0": GRID_LAMBDA0_LEAK, "k0": GRID_K0_LEAK, "sigma": GRID_SIGMA}
SYMBOLS = {"kappa": "κ", "lambda0": "λ0", "gamma0": "Γ0", "sigma": "σ"}  # a setting's name in the reports


def grid_study(disturbances: dict, grid: dict) -> list:
    """Per disturbance {name: (disturbance, command)}: PD once ("NAME|pd") and RL2AC on `grid` ("NAME")."""
    conds = []
    for name, (d, command) in disturbances.items():
        conds.append(Condition(GridPoint(name, (("law", "pd"),)).name, d, command=command, modes=("baseline",)))
        conds.append(Condition(name, d, command=command, settings={}, grid=dict(grid), modes=("proposed",)))
    return conds


def _grids(groups, rows) -> tuple[dict, dict, dict]:
    """({disturbance: its RL2AC grid's results rows [grid]}, {disturbance: their tracking errors
    [grid]}, the grid {axis: values}) of every grid that ran, in order; rows[i] is groups[i]'s
    (runner.run_experiment)."""
    row_of = {id(g): r for g, r in zip(groups, rows)}
    names = dict.fromkeys(g.grid_condition.name for g in groups
                          if g.grid_condition is not None and g.mode == "proposed")
    cells, errors, axes = {}, {}, {}
    for n in names:
        gs, axes = grid_groups(groups, n, "proposed")
        cells[n] = np.empty(gs.shape, dtype=object)
        for index, g in np.ndenumerate(gs):
            cells[n][index] = None if g is None else row_of[id(g)]
        errors[n] = grid_metrics(groups, n, "proposed", "tracking_error")[0]
    return cells, errors, axes


def _argmin(x, where=None):
    """The index of the least x [grid] (where `where`, first in the grid's order on a tie), None if
    there is none."""
    x = np.where(where, x, np.inf) if where is not None else x
    return tuple(int(i) for i in np.unravel_index(np.argmin(x), x.shape)) if np.isfinite(x).any() else None


def _heatmaps(score, axes: dict, x: str, y: str, xlabel, ylabel, path, title):
    """One heatmap of score [grid] over axes x (columns) and y (rows) per point of the other axes;
    path(coords) and title(coords) name it from those axes' coordinates {axis: value}."""
    rest = [a for a in axes if a not in (x, y)]
    s = np.transpose(score, [list(axes).index(a) for a in [y, x] + rest])  # [y, x, *rest]
    for index in itertools.product(*(range(len(axes[a])) for a in rest)):
        coords = {a: axes[a][i] for a, i in zip(rest, index)}
        plots.heatmap(s[(slice(None), slice(None)) + index], [xlabel(v) for v in axes[x]],
                      [ylabel(v) for v in axes[y]], path(coords), title(coords), "m/s")


def _others(coords: dict, known) -> str:
    """The file name's part for coordinates of axes beyond the known ones ("_k_hat_max30")."""
    return "".join(f"_{a}{v:g}" if isinstance(v, float) else f"_{a}{v}" for a, v in coords.items() if a not in known)


def gain_sweep():
    """A κ × λ0 × k0 × Γ0 grid, vmapped in one call, under a mix of the paper's disturbances.

    10 kg, the shipped policy's own margin (payload_sweep), and the paper's 19 kg, which every
    robot falls under within 0.3 s unless Γ starts near its bound (GRID_START "fast"). The RF-leg
    torque stays (every robot falls under it with the paper's setting: does any save it?)."""
    return grid_study(GAIN_DISTURBANCES, GAIN_GRID)


def _report_gains(groups, rows, out):
    """Score per setting: mean over disturbances of tracking error (falls count as full error)."""
    base = {base_name(r["condition"]): r for r in rows if r["mode"] == "baseline"}
    cells, errors, axes = _grids(groups, rows)
    if not cells:
        return []
    score = np.mean(np.stack(list(errors.values())), axis=0)  # [grid]
    best = _argmin(score)
    _heatmaps(score, axes, "kappa", "lambda0", lambda k: f"κ={k}", lambda lam: f"λ0={lam}",
              lambda c: out / f"tracking_error_k0_{c['k0']:g}_{c['start']}{_others(c, ('k0', 'start'))}.png",
              lambda c: f"mean tracking error (m/s), k0 = {c['k0']:g}, Γ0 = {gamma0(c['k0'], c['start']):g}"
              + "".join(f", {a} = {v}" for a, v in c.items() if a not in ("k0", "start")))
    tables.csv_rows(rows, out / "gain_sweep.csv")
    pd_err = float(np.mean([r["tracking_error"] for r in base.values()]))
    names = [SYMBOLS.get(k, k) for k in next(iter(cells.values())).flat[0]["settings"]]
    lines = ["", f"| disturbance | PD: tracking error, fall rate | best setting ({', '.join(names)}) | its tracking "
             "error, fall rate | the robust default's tracking error, fall rate |", "|---|---|---|---|---|"]
    for name, b in ((n, b) for n, b in base.items() if n in cells):
        mine, k = cells[name], _argmin(errors[name])
        lines.append(f"| {name} | {b['tracking_error']:.3f}, {b['fall_rate']:.2f} | "
                     f"{', '.join(f'{v:g}' for v in mine[k]['settings'].values())} | "
                     f"{mine[k]['tracking_error']:.3f}, {mine[k]['fall_rate']:.2f} | "
                     f"{mine[best]['tracking_error']:.3f}, {mine[best]['fall_rate']:.2f} |")
    best_settings = next(iter(cells.values()))[best]["settings"]
    return lines + [
        "",
        f"Mean tracking error over the {len(base)} disturbances: PD {pd_err:.4f} m/s; best RL2AC setting "
        + ", ".join(f"{SYMBOLS.get(k, k)} = {v:g}" for k, v in best_settings.items())
        + f": {score[best]:.4f} m/s (proposed robust default).",
    ]


def leakage_sweep():
    """A κ × λ0 × k0 × σ grid over the paper's 10 s: Eq. (12)'s K̂ drifts for as long as a robot walks
    (studies/k_hat_drift.py), and a leakage σ (σ-modification, `Params.sigma`; not in the paper)
    settles it. Does one leaky setting track under every disturbance and leave the undisturbed
    robot alone? The 4 s gain sweep cannot tell: the drift shows after it ends."""
    return grid_study(LEAK_DISTURBANCES, LEAK_GRID)


def _report_leakage(groups, rows, out):
    """Score per (κ, λ0, k0, σ): mean over the disturbances of the tracking error (a fall counts as the
    full error), as the gain sweep's; a heatmap κ × σ per (λ0, k0), and per disturbance PD, the paper's
    law at its best (σ = 0), the best leaky point and the best-scoring setting."""
    base = {base_name(r["condition"]): r for r in rows if r["mode"] == "baseline"}
    cells, errors, axes = _grids(groups, rows)
    if not cells:
        return []
    score = np.mean(np.stack(list(errors.values())), axis=0)  # [grid]
    sigma = np.asarray(axes["sigma"]).reshape([-1 if a == "sigma" else 1 for a in axes])  # broadcasts to [grid]
    paper = np.broadcast_to(sigma == 0.0, score.shape)  # the paper's law: no leakage
    best, paper_best = _argmin(score), _argmin(score, paper)
    _heatmaps(score, axes, "kappa", "sigma", lambda k: f"κ={k:g}", lambda s: f"σ={s:g}",
              lambda c: out / f"tracking_error_l{c['lambda0']:g}_k0_{c['k0']:g}{_others(c, ('lambda0', 'k0'))}.png",
              lambda c: f"mean tracking error (m/s), λ0 = {c['lambda0']:g}, k0 = {c['k0']:g}"
              + "".join(f", {a} = {v}" for a, v in c.items() if a not in ("lambda0", "k0")))
    tables.csv_rows(rows, out / "leakage_sweep.csv")
    first = next(iter(cells.values()))

    def cell(r):
        return f"{r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}], {r['fall_rate']:.2f}, {r['tracking_error']:.3f}"

    def name(k):
        return "(" + ", ".join(f"{SYMBOLS.get(a, a)} {v:g}" for a, v in first[k]["settings"].items()) + ")"

    lines = ["", "v_x [95% CI], fall rate, tracking error:", "",
             "| disturbance | PD | the paper's law (σ = 0) at its best here | the best leaky setting here (σ > 0) | "
             f"the best-scoring setting {name(best)} |", "|---|---|---|---|---|"]
    for d, err in errors.items():
        mine = cells[d]
        k0_, k1_ = _argmin(err, paper), _argmin(err, ~paper)
        lines.append(f"| {d} | {cell(base[d]) if d in base else '—'} | "
                     + (f"{name(k0_)}: {cell(mine[k0_])}" if k0_ is not None else "—") + " | "
                     + (f"{name(k1_)}: {cell(mine[k1_])}" if k1_ is not None else "—") + f" | {cell(mine[best])} |")
    lines += ["", f"Mean tracking error over the {len(errors)} disturbances: "
              + (f"PD {np.mean([b['tracking_error'] for b in base.values()]):.4f} m/s; " if base else "")
              + (f"the paper's law at its best {name(paper_best)} {score[paper_best]:.4f}; " if paper_best is not None else "")
              + f"best {name(best)} {score[best]:.4f} m/s."]
    return lines
