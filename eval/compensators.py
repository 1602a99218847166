"""The compensators experiment: every 1 kHz law (RL2AC, its ablations, the integral law, the DOB)
on the same robots and seeds under the paper's disturbances, each law at its default and on its grid.

Each condition, or each point of a condition's grid (the integral laws' Ki x tau_i,max,
eval/grid_axes.py), is one GridPoint (eval/conditions.py): the disturbance, the law's word
("rl2ac", "integral", "integral_now", "dob") and the law's coordinates; the report reads a row's
disturbance and law from its point, never from its name's text. RL2AC's grid (Γ0 = 1 with
k0 = 20, and a fast start with a larger k0, at each κ × λ0) and the DOB's (J_n x 1 leaves its
coordinate out) are not products of one value per coordinate, so their points are conditions of
their own.
"""

from __future__ import annotations

import itertools

from eval import plots, tables
from eval.conditions import (COMPENSATOR_DISTURBANCES, COMPENSATOR_MODES, FAST_START_19KG, GRID_CUTOFF,  # noqa: F401
                             GRID_INERTIA_SCALE, GRID_KAPPA, GRID_KI, GRID_LAMBDA0, GRID_SWING_LEAK, GRID_TAU_I,
                             INTEGRAL_LAWS, PAPER_SETTINGS, ROBUST_SETTINGS, GridPoint, disturbance)
from eval.sweeps import Condition


def compensators():
    """Every law on the same robots and seeds, under the paper's disturbances. Each law
    runs at its default and over a grid (one vmapped program per law), and the report compares
    each at its best grid point, so no law is handicapped by a bad setting."""
    # Every law and grid point on the undisturbed robot too: a compensator that changes a gait with
    # nothing to compensate fights the policy (the integral law and the DOB do; RL2AC does not),
    # and the report gives what each disturbance's best setting costs there.
    nominal = ("nominal", (disturbance("none"), (0.5, 0.0, 0.0), "heavy_load"))
    conds = []
    for name, (d, command, paper_key) in (nominal,) + tuple(COMPENSATOR_DISTURBANCES.items()):
        s = dict(PAPER_SETTINGS[paper_key])

        def point(law, *coords):
            return GridPoint(name, (("law", law),) + coords).name

        conds.append(Condition(name, d, command=command, settings=s, modes=COMPENSATOR_MODES))
        # the leaky one-for-all setting (`--rl2ac-settings robust`): over 10 s the paper's law
        # drifts ("K̂ drifts" in RESULTS.md), so a comparison at the paper's durations needs it
        conds.append(Condition(point("rl2ac", ("variant", "robust")), d, command=command,
                               settings=dict(ROBUST_SETTINGS), modes=("proposed",)))
        for kappa, lam in itertools.product(GRID_KAPPA, GRID_LAMBDA0):
            conds.append(Condition(point("rl2ac", ("kappa", kappa), ("lambda0", lam)), d, command=command,
                                   settings=dict(kappa=kappa, lambda0=lam, k0=20.0), modes=("proposed",)))
            # and fast-starting (heavy_load's FAST_START_19KG), the only RL2AC that carries 19 kg
            conds.append(Condition(point("rl2ac", ("kappa", kappa), ("lambda0", lam), ("start", "fast")), d,
                                   command=command, settings=dict(kappa=kappa, lambda0=lam, **FAST_START_19KG),
                                   modes=("proposed",)))
        for law in INTEGRAL_LAWS:  # Ki x tau_i,max (x the swing leak where it has more than one value)
            leak = {"swing_leak": GRID_SWING_LEAK[law]} if len(GRID_SWING_LEAK[law]) > 1 else {}
            conds.append(Condition(name, d, command=command, modes=(law,),
                                   grid={"law": (law,), "ki": GRID_KI, "tau_i_max": GRID_TAU_I, **leak}))
        for wc, js in itertools.product(GRID_CUTOFF, GRID_INERTIA_SCALE):
            scale = {"inertia_scale": js} if js != 1.0 else {}  # J_n x 1: the classical observer
            conds.append(Condition(point("dob", ("cutoff", wc), *scale.items()), d, command=command,
                                   law_settings={"dob": dict(cutoff=wc, **scale)}, modes=("dob",)))
    return conds


def _point(row) -> GridPoint:
    return GridPoint.of(row["condition"])


def _in_grid(row, name: str, grid_law: str) -> bool:
    """A row of disturbance `name`'s grid of law `grid_law` (the robust point included)."""
    p = _point(row)
    return p.base == name and p.law == grid_law and len(p.coords) > 1


def _report_compensators(groups, rows, out):
    """Per disturbance: each law at its default and at its best grid point (least tracking error)."""
    lines = ["", "| disturbance | law | setting | mean v_x (m/s) [95% CI] | fall rate | tracking error (m/s) |",
             "|---|---|---|---|---:|---:|"]
    best_rows = []
    for name in ("nominal",) + tuple(COMPENSATOR_DISTURBANCES):
        mine = [r for r in rows if _point(r).base == name]
        if not mine:  # left out by --only
            continue
        for law in ("baseline",) + COMPENSATOR_MODES[1:]:
            default = [r for r in mine if r["condition"] == name and r["mode"] == law]
            grid = _grid_rows(mine, name, {"proposed": "rl2ac"}.get(law, law))
            robust = [r for r in mine if _point(r).robust] if law == "proposed" else []
            for label, cand in (("default", default), ("robust, leaky", robust), ("best of grid", grid)):
                if not cand:
                    continue
                r = min(cand, key=lambda r: r["tracking_error"])
                setting = "—" if r["settings"] is None else (
                    ", ".join(f"{k}={v:g}" for k, v in sorted(r["settings"].items())) or "env defaults")
                lines.append(f"| {name} | {law} ({label}) | {setting} | {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, "
                             f"{r['vx_ci95'][1]:.3f}] | {r['fall_rate']:.2f} | {r['tracking_error']:.3f} |")
                if label == "best of grid" or (label == "default" and not grid):
                    best_rows.append(dict(r, condition=name, mode=law))
                elif label == "robust, leaky":
                    best_rows.append(dict(r, condition=name, mode="proposed (robust)"))
        plots.law_bars([b for b in best_rows if b["condition"] == name], out / f"{name}.png",
                       f"{name}: tracking error per law (best setting)")
    lines += _law_winners(rows)
    lines += _undisturbed_price(rows)
    tables.csv_rows(rows, out / "compensators.csv")
    lines += ["", "Grids: RL2AC κ × λ0 = " + f"{GRID_KAPPA} × {GRID_LAMBDA0}, each with k0 = 20, Γ0 = 1 and with "
              f"k0 = {FAST_START_19KG['k0']:g}, Γ0 = {FAST_START_19KG['gamma0']:g}, and ROBUST_SETTINGS "
              f"({', '.join(f'{k} {v:g}' for k, v in ROBUST_SETTINGS.items())}); integral Ki × τ_i,max = "
              f"{GRID_KI} × {GRID_TAU_I}, referenced to q_r and to the reference for now (integral_now, also × swing leak "
              f"{GRID_SWING_LEAK['integral_now']} /s); DOB ω_c × J_n scale = {GRID_CUTOFF} × "
              f"{GRID_INERTIA_SCALE} (J_n from the mass matrix)."]
    return lines


# The compared laws: each at the best of its default, its grid (and, for RL2AC, the leaky robust row).
# The ablations are parts of RL2AC, not alternatives to it: the table above has them.
MOST_FALL = 0.5  # a winner with more of its robots down than this gets the fewest-falls note
LAW_FAMILIES = {"PD": "baseline", "RL2AC": "proposed", "integral": "integral", "integral_now": "integral_now",
                "DOB": "dob"}


def _law_winners(rows) -> list[str]:
    """Per disturbance: which law tracks best and by how much. Each law at its least-tracking-error
    setting (default, grid, robust); the winner against the runner-up with both 95% CIs on the
    tracking error, and whether they are apart. The pick is made on the robots it is reported on,
    so a margin inside the CIs is no win."""
    lines, falling = [], []
    for name in COMPENSATOR_DISTURBANCES:
        best, steadiest = {}, {}
        for family, mode in LAW_FAMILIES.items():
            grid_law = {"proposed": "rl2ac", "baseline": "pd"}.get(mode, mode)
            cand = [r for r in rows if r["mode"] == mode and (r["condition"] == name or _in_grid(r, name, grid_law))]
            if cand:
                best[family] = min(cand, key=lambda r: r["tracking_error"])
                steadiest[family] = min(cand, key=lambda r: (r["fall_rate"], r["tracking_error"]))
        if len(best) < 2:
            continue
        (w, rw), (u, ru) = sorted(best.items(), key=lambda kv: kv[1]["tracking_error"])[:2]
        if rw["fall_rate"] > MOST_FALL:  # a fallen robot's error is about the command: no ranking
            f, rf = min(steadiest.items(), key=lambda kv: (kv[1]["fall_rate"], kv[1]["tracking_error"]))
            falling.append(f"{name} ({w} {rw['fall_rate']:.0%} down; fewest falls: {f}, {rf['fall_rate']:.0%})")
        wci, uci = rw.get("tracking_error_ci95"), ru.get("tracking_error_ci95")
        apart = "—" if wci is None or uci is None else ("yes" if wci[1] < uci[0] else "no")

        def te(r):
            ci = r.get("tracking_error_ci95")
            return f"{r['tracking_error']:.3f}" + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "")

        lines.append(f"| {name} | {w} | {te(rw)} | {rw['mean_vx']:.3f}, {rw['fall_rate']:.2f} | {u} | {te(ru)} | "
                     f"{ru['mean_vx']:.3f}, {ru['fall_rate']:.2f} | {ru['tracking_error'] - rw['tracking_error']:.3f} | "
                     f"{apart} |")
    if not lines:
        return []
    note = ["", "Most of the winner's robots fall under " + "; ".join(falling) + ": there the least tracking "
            "error does not rank the laws (a fallen robot's error is about the command's)."] if falling else []
    return ["", "Which law wins (least tracking error, each law at its best setting; ablations left out):", "",
            "| disturbance | winner | its tracking error [95% CI] | its v_x, falls | runner-up | its tracking error "
            "[95% CI] | its v_x, falls | margin (m/s) | CIs apart |", "|---|---|---|---|---|---|---|---:|---|"] + lines + note


def _undisturbed_price(rows) -> list[str]:
    """Each disturbance's best grid setting per law, run on the undisturbed robot: what a setting
    that wins under one disturbance costs a robot with nothing to compensate (v_x and tracking
    error against PD's, same robots). Needs the nominal grid rows; [] without them (--only)."""
    by_cond = {(r["condition"], r["mode"]): r for r in rows}
    pd = by_cond.get(("nominal", "baseline"))
    if pd is None:
        return []
    lines = ["", "What each disturbance's best setting costs undisturbed (the same setting on the nominal "
             f"robots; PD there: v_x {pd['mean_vx']:.3f}, tracking error {pd['tracking_error']:.3f}):", "",
             "| best under | law | setting | undisturbed v_x (m/s) [95% CI] | fall rate | tracking error (m/s) |",
             "|---|---|---|---|---:|---:|"]
    for name in COMPENSATOR_DISTURBANCES:
        for law, grid_law in (("proposed", "rl2ac"),) + tuple((m, m) for m in INTEGRAL_LAWS) + (("dob", "dob"),):
            grid = _grid_rows(rows, name, grid_law)
            if not grid:
                continue
            best = min(grid, key=lambda r: r["tracking_error"])
            twin = by_cond.get((_point(best).on("nominal").name, best["mode"]))
            if twin is None:
                continue
            setting = ", ".join(f"{k}={v:g}" for k, v in sorted((best["settings"] or {}).items())) or "env defaults"
            lines.append(f"| {name} | {law} | {setting} | {twin['mean_vx']:.3f} [{twin['vx_ci95'][0]:.3f}, "
                         f"{twin['vx_ci95'][1]:.3f}] | {twin['fall_rate']:.2f} | {twin['tracking_error']:.3f} |")
    return lines if len(lines) > 5 else []  # a header with no row says nothing


def _grid_rows(rows, name: str, grid_law: str) -> list[dict]:
    """The rows of one disturbance's grid for one law ("rl2ac", "integral", "integral_now", "dob"), without the
    leaky robust row, which the report shows on its own."""
    return [r for r in rows if _in_grid(r, name, grid_law) and not _point(r).robust]

