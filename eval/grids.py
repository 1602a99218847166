"""The grid studies: gain_sweep (κ × λ0 × k0 × Γ0 start) and leakage_sweep (κ × λ0 × k0 × σ).

Each disturbance runs PD once and RL2AC at every point of its grid (`GAIN_GRID`, `LEAK_GRID`:
{axis: values}), every point one Condition named by its GridPoint (eval/conditions.py); the
reports score each setting by its mean tracking error over the disturbances. A new axis is one
more entry in the grid's dict: a field of RL2AC's settings (rl2ac_jax/controller.py Params),
which every point then sets.
"""

from __future__ import annotations

import itertools

import numpy as np

from eval import plots, tables
from eval.conditions import (FAST_START, GAIN_DISTURBANCES, GRID_K0, GRID_K0_LEAK, GRID_KAPPA,  # noqa: F401
                             GRID_KAPPA_LEAK, GRID_LAMBDA0, GRID_LAMBDA0_LEAK, GRID_SIGMA, GRID_START,
                             LEAK_DISTURBANCES, GridPoint, base_name, gamma0, grid_points)
from eval.sweeps import Condition

# {axis: values}, the first axis slowest. "start" sets Γ0 from k0 (gamma0()); any other axis is a
# field of RL2AC's settings.
GAIN_GRID = {"kappa": GRID_KAPPA, "lambda0": GRID_LAMBDA0, "k0": GRID_K0, "start": GRID_START}
LEAK_GRID = {"kappa": GRID_KAPPA_LEAK, "lambda0": GRID_LAMBDA0_LEAK, "k0": GRID_K0_LEAK, "sigma": GRID_SIGMA}


def point_settings(point: GridPoint) -> dict:
    """RL2AC's settings at a grid point: each coordinate a field, "start" Γ0 from the point's k0."""
    coords = dict(point.coords)
    return {("gamma0" if axis == "start" else axis): (gamma0(coords["k0"], v) if axis == "start" else v)
            for axis, v in point.coords}


def grid_study(disturbances: dict, grid: dict) -> list:
    """Per disturbance {name: (disturbance, command)}: PD once ("NAME|pd") and RL2AC at every point of `grid`."""
    conds = []
    for name, (d, command) in disturbances.items():
        conds.append(Condition(GridPoint(name, (("law", "pd"),)).name, d, command=command, modes=("baseline",)))
        for point in grid_points(name, grid):
            conds.append(Condition(point.name, d, command=command, settings=point_settings(point),
                                   modes=("proposed",)))
    return conds


def gain_sweep():
    """A κ × λ0 × k0 × Γ0 grid, vmapped in one call, under a mix of the paper's disturbances.

    10 kg, the shipped policy's own margin (payload_sweep), and the paper's 19 kg, which every
    robot falls under within 0.3 s unless Γ starts near its bound (GRID_START "fast"). The RF-leg
    torque stays (every robot falls under it with the paper's setting: does any save it?)."""
    return grid_study(GAIN_DISTURBANCES, GAIN_GRID)


def _report_gains(groups, rows, out):
    """Score per setting: mean over disturbances of tracking error (falls count as full error)."""
    base = {base_name(r["condition"]): r for r in rows if r["mode"] == "baseline"}
    score = {}
    for r in rows:
        if r["mode"] != "proposed":
            continue
        s = r["settings"]
        score.setdefault(_grid_key(s), []).append(r["tracking_error"])
    mean_score = {k: float(np.mean(v)) for k, v in score.items()}
    best = min(mean_score, key=mean_score.get)
    for k0, start in itertools.product(GRID_K0, GRID_START):
        m = np.array([[mean_score[(kp, lam, k0, gamma0(k0, start))] for kp in GRID_KAPPA] for lam in GRID_LAMBDA0])
        plots.heatmap(m, [f"κ={k}" for k in GRID_KAPPA], [f"λ0={lam}" for lam in GRID_LAMBDA0],
                      out / f"tracking_error_k0_{k0:g}_{start}.png",
                      f"mean tracking error (m/s), k0 = {k0:g}, Γ0 = {gamma0(k0, start):g}", "m/s")
    tables.csv_rows(rows, out / "gain_sweep.csv")
    pd_err = float(np.mean([r["tracking_error"] for r in base.values()]))
    lines = ["", "| disturbance | PD: tracking error, fall rate | best setting (κ, λ0, k0, Γ0) | its tracking error, "
             "fall rate | the robust default's tracking error, fall rate |", "|---|---|---|---|---|"]
    for name, b in base.items():
        mine = {_grid_key(r["settings"]): r for r in rows
                if r["mode"] == "proposed" and base_name(r["condition"]) == name}
        k = min(mine, key=lambda k: mine[k]["tracking_error"])
        lines.append(f"| {name} | {b['tracking_error']:.3f}, {b['fall_rate']:.2f} | {', '.join(f'{v:g}' for v in k)} | "
                     f"{mine[k]['tracking_error']:.3f}, {mine[k]['fall_rate']:.2f} | "
                     f"{mine[best]['tracking_error']:.3f}, {mine[best]['fall_rate']:.2f} |")
    return lines + [
        "",
        f"Mean tracking error over the {len(base)} disturbances: PD {pd_err:.4f} m/s; best RL2AC setting "
        f"κ = {best[0]:g}, λ0 = {best[1]:g}, k0 = {best[2]:g}, Γ0 = {best[3]:g}: {mean_score[best]:.4f} m/s "
        f"(proposed robust default).",
    ]


def _grid_key(settings: dict) -> tuple[float, float, float, float]:
    """(κ, λ0, k0, Γ0) of a row's settings (Γ0 1 where a row predates the Γ0 axis)."""
    return (settings["kappa"], settings["lambda0"], settings["k0"], float(settings.get("gamma0", 1.0)))



def leakage_sweep():
    """A κ × λ0 × k0 × σ grid over the paper's 10 s: Eq. (12)'s K̂ drifts for as long as a robot walks
    (studies/k_hat_drift.py), and a leakage σ (σ-modification, `Params.sigma`; not in the paper)
    settles it. Does one leaky setting track under every disturbance and leave the undisturbed
    robot alone? The 4 s gain sweep cannot tell: the drift shows after it ends."""
    return grid_study(LEAK_DISTURBANCES, LEAK_GRID)


def _leak_key(settings: dict) -> tuple[float, float, float, float]:
    """(κ, λ0, k0, σ) of a leakage_sweep row."""
    return (settings["kappa"], settings["lambda0"], settings["k0"], float(settings.get("sigma", 0.0)))


def _report_leakage(groups, rows, out):
    """Score per (κ, λ0, k0, σ): mean over the disturbances of the tracking error (a fall counts as the
    full error), as the gain sweep's; a heatmap κ × σ per (λ0, k0), and per disturbance PD, the paper's
    law at its best (σ = 0), the best leaky point and the best-scoring setting."""
    prop = [r for r in rows if r["mode"] == "proposed"]
    base = {base_name(r["condition"]): r for r in rows if r["mode"] == "baseline"}
    per = {}
    for r in prop:
        per.setdefault(base_name(r["condition"]), {})[_leak_key(r["settings"])] = r
    keys = set.intersection(*(set(v) for v in per.values())) if per else set()
    if not keys:
        return []
    score = {k: float(np.mean([per[d][k]["tracking_error"] for d in per])) for k in keys}
    best = min(score, key=score.get)
    paper_best = min((k for k in keys if k[3] == 0.0), key=score.get, default=None)
    for lam, k0 in itertools.product(GRID_LAMBDA0_LEAK, GRID_K0_LEAK):
        if any((kp, lam, k0, sg) not in score for kp in GRID_KAPPA_LEAK for sg in GRID_SIGMA):
            continue
        m = np.array([[score[(kp, lam, k0, sg)] for kp in GRID_KAPPA_LEAK] for sg in GRID_SIGMA])
        plots.heatmap(m, [f"κ={k:g}" for k in GRID_KAPPA_LEAK], [f"σ={s:g}" for s in GRID_SIGMA],
                      out / f"tracking_error_l{lam:g}_k0_{k0:g}.png",
                      f"mean tracking error (m/s), λ0 = {lam:g}, k0 = {k0:g}", "m/s")
    tables.csv_rows(rows, out / "leakage_sweep.csv")

    def cell(r):
        return f"{r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}], {r['fall_rate']:.2f}, {r['tracking_error']:.3f}"

    def name(k):
        return f"(κ {k[0]:g}, λ0 {k[1]:g}, k0 {k[2]:g}, σ {k[3]:g})"

    lines = ["", "v_x [95% CI], fall rate, tracking error:", "",
             "| disturbance | PD | the paper's law (σ = 0) at its best here | the best leaky setting here (σ > 0) | "
             f"the best-scoring setting {name(best)} |", "|---|---|---|---|---|"]
    for d, mine in per.items():
        k0_ = min((k for k in mine if k[3] == 0.0), key=lambda k: mine[k]["tracking_error"], default=None)
        k1_ = min((k for k in mine if k[3] > 0.0), key=lambda k: mine[k]["tracking_error"], default=None)
        lines.append(f"| {d} | {cell(base[d]) if d in base else '—'} | "
                     + (f"{name(k0_)}: {cell(mine[k0_])}" if k0_ else "—") + " | "
                     + (f"{name(k1_)}: {cell(mine[k1_])}" if k1_ else "—") + f" | {cell(mine[best])} |")
    lines += ["", f"Mean tracking error over the {len(per)} disturbances: "
              + (f"PD {np.mean([b['tracking_error'] for b in base.values()]):.4f} m/s; " if base else "")
              + (f"the paper's law at its best {name(paper_best)} {score[paper_best]:.4f}; " if paper_best else "")
              + f"best {name(best)} {score[best]:.4f} m/s."]
    return lines

