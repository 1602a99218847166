"""The paper's experiments (Sections VI-VII) as named sweeps, and the registry `python -m eval` runs.

Each experiment lists its Conditions (disturbance, command, RL2AC settings from the paper) and
the figures it draws; `run_experiment` runs them as one batched sweep and writes
OUT/NAME/results.json, a CSV per figure, PNG plots and table.md with the paper's numbers beside
ours.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from envs.a1 import disturbance as D
from eval import batch, io, plots, sweeps
from rl2ac_jax import laws
from rl2ac_jax.controller import PAPER_SETTINGS, ROBUST_SETTINGS

DT = 0.02  # policy step


@dataclasses.dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    conditions: Optional[Callable] = None  # () -> list[Condition]
    report: Optional[Callable] = None  # (groups, rows, out) -> list of markdown lines
    paper: str = ""  # what the paper reports, for the table
    default_seconds: float = 10.0
    run: Optional[Callable] = None  # a custom runner (args) -> dict, for non-sweep experiments
    terrain: bool = False  # on terrain: runs the rough-terrain policy by default (eval.policies)


def _nominal(command=(0.5, 0.0, 0.0), name="nominal"):
    return sweeps.Condition(name, D.none(), command=command, modes=("original",))


# ---- the experiments ---------------------------------------------------------------------------


def heavy_load():
    s = PAPER_SETTINGS["heavy_load"]
    # The paper gives κ, λ0 and k0 but not Γ(0); with Γ0 = 1 K̂ rises over about a second and the
    # shipped policy falls at 0.3 s in both modes. FAST_START_19KG starts Γ just below a larger
    # bound (not the paper's setting; studies/heavy_load_fast_start.py, RESULTS.md). Its
    # Baseline is payload_19kg's (PD does not depend on RL2AC's settings): Proposed only.
    return [_nominal(), sweeps.Condition("payload_19kg", D.payload(19.0), settings=s, value=19.0),
            sweeps.Condition("payload_19kg_fast_start", D.payload(19.0), settings={**s, **FAST_START_19KG},
                             modes=("proposed",), value=19.0)]


FAST_START = 0.98  # Γ0 / k0 of a fast start (Eq. 14 needs ‖Γ0‖ < k0)
FAST_START_19KG = dict(k0=200.0, gamma0=FAST_START * 200.0)  # RL2AC's bound and Γ(0): 200, 196


def _report_heavy(groups, rows, out):
    plots.velocity_vs_time(groups, DT, out / "velocity.png", "Heavy load 19 kg (Fig. 6b)", command=0.5)
    plots.gait_diagram(groups, DT, out / "gait.png", "Gait with heavy load (Fig. 7)")
    plots.joint_traces([g for g in groups if g.mode == "proposed"], "k_hat", DT, out / "gains_FR.png",
                       "Gain change of the FR leg (Fig. 8)", "K_hat", joints=range(3))
    _csv_traces(groups, out / "velocity.csv", "vx")
    return []


def payload_sweep():
    s = PAPER_SETTINGS["heavy_load"]
    # The paper sweeps -5..15 kg; our trunk is 4.713 kg, so -5 kg would leave it a negative mass:
    # the sweep starts at -4 kg.
    return [_nominal()] + [
        sweeps.Condition(f"payload_{m:+d}kg", D.payload(float(m)), settings=s, value=float(m)) for m in range(-4, 16)
    ]


def _report_payload(groups, rows, out):
    plots.series(rows, "payload (kg)", out / "vx_vs_payload.png", "Actual v_x with payloads (Fig. 10)")
    _csv_rows(rows, out / "vx_vs_payload.csv")
    return []


# The RF torque with its hip part mirrored (+10.3 Nm), the one leg torque a policy walks under here.
RF_TORQUE_HIP_MIRRORED = (-D.RF_LEG_TORQUE[0],) + tuple(D.RF_LEG_TORQUE[1:])  # (hip, thigh, calf) Nm


def leg_torque():
    s = PAPER_SETTINGS["leg_torque"]
    # From the reset, and from 1 s on, when the robot is walking (the paper does not say which).
    # And with the hip part mirrored (+10.3 Nm): the paper describes an inward movement of the RF
    # leg; on our FR (hip axis +x) -10.3 Nm swings the foot outward (studies/leg_torque_variants.py).
    return [_nominal(), sweeps.Condition("rf_torque", D.leg_torque("FR"), settings=s),
            sweeps.Condition("rf_torque_from_1s", D.leg_torque("FR", onset=LEG_TORQUE_ONSET), settings=s),
            sweeps.Condition("rf_torque_hip_mirrored", D.leg_torque("FR", RF_TORQUE_HIP_MIRRORED), settings=s)]


LEG_TORQUE_ONSET = 1.0  # s


def _report_leg(groups, rows, out):
    plots.velocity_vs_time(groups, DT, out / "velocity.png", "Torque disturbance on the RF leg (Fig. 11b)", command=0.5)
    plots.gravity_projection(groups, DT, out / "gravity.png", "Gravity projection (Fig. 12)")
    prop = [g for g in groups if g.mode == "proposed"]
    plots.joint_traces(prop, "tau_comp", DT, out / "compensation_FR.png", "Torque estimation, RF leg (Fig. 13)", "Nm", joints=range(3))
    plots.joint_traces(prop, "k_hat", DT, out / "gains.png", "Gain change, all joints (Fig. 14)", "K_hat")
    _csv_traces(groups, out / "velocity.csv", "vx")
    return []


def lateral_torque():
    s = PAPER_SETTINGS["lateral_torque"]
    # "a 3 kg dumbbell on the right side of the shelf about 0.3 m away from its base origin".
    return [_nominal(), sweeps.Condition("dumbbell_3kg_right", D.payload(3.0, (0.0, -0.3, 0.0)), settings=s)]


def _report_lateral(groups, rows, out):
    plots.paths(groups, out / "path.png", "Robot path with a lateral torque (Fig. 15)")
    prop = [g for g in groups if g.mode == "proposed"]
    plots.joint_traces(prop, "k_hat", DT, out / "gains.png", "Gain change with lateral torque (Fig. 16)", "K_hat")
    plots.joint_traces(groups, "q_minus_qr", DT, out / "q_minus_qr.png", "q - q_r tracking (Fig. 17)", "rad")
    _csv_rows(rows, out / "gait.csv", extra=("lateral_deviation", "yaw_drift", "gait_frequency", "joint_amplitude"))
    return [
        "",
        "Gait of the RF (our FR) leg (Fig. 18): touch-downs per second and joint amplitude (rad).",
        "",
        "| mode | FR gait frequency (Hz) | FR hip / thigh / calf amplitude | lateral deviation (m) |",
        "|---|---|---|---|",
    ] + [
        f"| {r['mode']} | {r['gait_frequency'][0]:.2f} | {' / '.join(f'{x:.3f}' for x in r['joint_amplitude'][:3])} "
        f"| {r['lateral_deviation']:+.3f} |"
        for r in rows
    ]


STAIRS = ("stairs", "stairs_up", -1)  # the grid's hardest stairs tile: 0.15 m steps (Fig. 9)


def stairs_payload():
    s = PAPER_SETTINGS["stairs_payload"]
    return [sweeps.Condition(f"stairs_{m}kg", D.payload(float(m)), settings=s, value=float(m), terrain=STAIRS)
            for m in range(4, 18)]


def _largest_climbed(rows, mode, rate=0.5):
    ok = [r["value"] for r in rows if r["mode"] == mode and r["climb_rate"] >= rate]
    return max(ok) if ok else None


def _report_stairs(groups, rows, out):
    plots.series(rows, "payload (kg)", out / "climb_rate.png", "Climbing 0.15 m stairs with payloads (Fig. 9)",
                 metric="climb_rate", ylabel=f"fraction that rose {sweeps.CLIMB_HEIGHT} m")
    _csv_rows(rows, out / "stairs.csv", extra=("height_gain", "climb_rate"))
    base, prop = _largest_climbed(rows, "baseline"), _largest_climbed(rows, "proposed")
    return ["", f"Largest payload climbed by at least half the robots: baseline {base} kg, RL2AC {prop} kg "
                "(paper: 11 kg without RL2AC, 14 kg with it)."]


FIG22_ORDER = ("plane", "lawn", "sand", "mound", "cobbles", "shrubs")


def terrains():
    s = PAPER_SETTINGS["terrains"]
    return [sweeps.Condition(t, D.none(), settings=s, value=float(i), terrain=("fig22", t, 0))
            for i, t in enumerate(FIG22_ORDER)]


def _report_terrains(groups, rows, out):
    plots.series(rows, "terrain (0 plane ... 5 shrubs)", out / "terrains.png",
                 "Velocity on the Fig. 22 terrain stand-ins", reference=([0, 5], [0.5, 0.5]))
    _csv_rows(rows, out / "terrains.csv")
    by = {(r["condition"], r["mode"]): r for r in rows}
    both = [t for t in FIG22_ORDER if (t, "baseline") in by and (t, "proposed") in by]
    if not both:  # e.g. --modes proposed,no_composite: nothing to compare against
        return ["", "The Fig. 22 comparison needs the baseline and proposed modes of a terrain; this run has none."]
    gains = [(by[t, "baseline"]["tracking_error"] - by[t, "proposed"]["tracking_error"]) / max(by[t, "baseline"]["tracking_error"], 1e-9)
             for t in both]

    def drop(mode):
        if ("plane", mode) not in by or ("shrubs", mode) not in by:
            return float("nan")
        v0, v5 = by["plane", mode]["mean_vx"], by["shrubs", mode]["mean_vx"]
        return (v0 - v5) / v0 if abs(v0) > 1e-6 else float("nan")

    over = "the six terrains" if len(both) == len(FIG22_ORDER) else ", ".join(both)
    return ["", f"Tracking error improvement of RL2AC over the baseline, mean over {over}: "
                f"{100 * float(np.mean(gains)):.1f}% (paper: 21.38%). Velocity drop plane -> shrubs: "
                f"baseline {100 * drop('baseline'):.1f}%, RL2AC {100 * drop('proposed'):.1f}% (paper: 43.4% vs 30.1%). "
                "Terrains are simulation stand-ins (envs/a1/terrain.py FIG22), not the paper's real ones."]


SLOW_COMMANDS = np.round(np.arange(0.10, 0.30 + 1e-9, 0.02), 2)


def slow_motion():
    s = PAPER_SETTINGS["slow_motion"]
    gap = D.sim_to_real()
    conds = []
    for v in SLOW_COMMANDS:
        cmd = (float(v), 0.0, 0.0)
        conds.append(sweeps.Condition(f"cmd_{v:.2f}", gap, command=cmd, settings=s, value=float(v),
                                      modes=("original", "baseline", "proposed")))
    return conds


def _report_slow(groups, rows, out):
    ref = (list(SLOW_COMMANDS), list(SLOW_COMMANDS))
    plots.series([r for r in rows if r["mode"] != "original"], "command v_x (m/s)", out / "slow_motion.png",
                 "Slow motion under a sim-to-real gap (Fig. 21)", reference=ref)
    at02 = [g for g in groups if g.condition.name == "cmd_0.20"]
    plots.velocity_vs_time(at02, DT, out / "velocity_0.20.png", "Command 0.2 m/s (Fig. 19)", command=0.2)
    _csv_rows(rows, out / "slow_motion.csv")
    return []


def gain_sweep():
    """A κ × λ0 × k0 × Γ0 grid, vmapped in one call, under a mix of the paper's disturbances.

    10 kg, the shipped policy's own margin (payload_sweep), and the paper's 19 kg, which every
    robot falls under within 0.3 s unless Γ starts near its bound (GRID_START "fast"). The RF-leg
    torque stays (every robot falls under it with the paper's setting: does any save it?)."""
    conds = []
    for name, (d, command) in GAIN_DISTURBANCES.items():
        conds.append(sweeps.Condition(f"{name}|pd", d, command=command, modes=("baseline",)))
        for kappa, lam, k0, start in itertools.product(GRID_KAPPA, GRID_LAMBDA0, GRID_K0, GRID_START):
            conds.append(sweeps.Condition(f"{name}|k{kappa}|l{lam}|k0{k0}|{start}", d, command=command,
                                          settings=dict(kappa=kappa, lambda0=lam, k0=k0, gamma0=gamma0(k0, start)),
                                          modes=("proposed",)))
    return conds


def gamma0(k0: float, start: str) -> float:
    """Γ0 of a grid point: "slow", the paper's implicit Γ(0) = 1 (K̂ then rises over about a second
    under 19 kg); "fast", just below the bound k0 (Eq. 14 needs ‖Γ0‖ < k0), so adaptation runs near
    full rate from the first substep (studies/heavy_load_fast_start.py)."""
    if start == "slow":
        return min(1.0, 0.5 * k0)
    if start == "fast":
        return FAST_START * k0
    raise ValueError(f"start={start!r}: must be one of {GRID_START}")


GAIN_DISTURBANCES = {  # name: (disturbance, command)
    "payload_10kg": (D.payload(10.0), (0.5, 0.0, 0.0)),
    "payload_19kg": (D.payload(19.0), (0.5, 0.0, 0.0)),  # survivable with a fast start only
    "rf_torque": (D.leg_torque("FR"), (0.5, 0.0, 0.0)),
    "dumbbell_3kg_right": (D.payload(3.0, (0.0, -0.3, 0.0)), (0.5, 0.0, 0.0)),
    "sim_to_real_0.2": (D.sim_to_real(), (0.2, 0.0, 0.0)),
}


GRID_KAPPA = (0.0, 1.2, 4.5, 10.0, 25.0)
GRID_LAMBDA0 = (0.3, 1.0, 3.0)
GRID_K0 = (5.0, 20.0, 50.0, 200.0)
GRID_START = ("slow", "fast")  # Γ0 = 1, or FAST_START k0 (gamma0())


def _report_gains(groups, rows, out):
    """Score per setting: mean over disturbances of tracking error (falls count as full error)."""
    base = {r["condition"].split("|")[0]: r for r in rows if r["mode"] == "baseline"}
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
    _csv_rows(rows, out / "gain_sweep.csv")
    pd_err = float(np.mean([r["tracking_error"] for r in base.values()]))
    lines = ["", "| disturbance | PD: tracking error, fall rate | best setting (κ, λ0, k0, Γ0) | its tracking error, "
             "fall rate | the robust default's tracking error, fall rate |", "|---|---|---|---|---|"]
    for name, b in base.items():
        mine = {_grid_key(r["settings"]): r for r in rows
                if r["mode"] == "proposed" and r["condition"].split("|")[0] == name}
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
    conds = []
    for name, (d, command) in LEAK_DISTURBANCES.items():
        conds.append(sweeps.Condition(f"{name}|pd", d, command=command, modes=("baseline",)))
        for kappa, lam, k0, sigma in itertools.product(GRID_KAPPA_LEAK, GRID_LAMBDA0_LEAK, GRID_K0_LEAK, GRID_SIGMA):
            conds.append(sweeps.Condition(f"{name}|k{kappa}|l{lam}|k0{k0}|s{sigma}", d, command=command,
                                          settings=dict(kappa=kappa, lambda0=lam, k0=k0, sigma=sigma),
                                          modes=("proposed",)))
    return conds


# The undisturbed robot first: a compensator that drifts with nothing to compensate costs a user
# every run; then three disturbances the shipped policy survives with PD (19 kg and the RF torque
# need a fast start or nothing helps; gain_sweep and k_hat_drift cover them).
LEAK_DISTURBANCES = {"none": (D.none(), (0.5, 0.0, 0.0)),
                     **{k: GAIN_DISTURBANCES[k] for k in ("payload_10kg", "dumbbell_3kg_right", "sim_to_real_0.2")}}
GRID_KAPPA_LEAK = (1.2, 4.5, 10.0)  # the paper's κ values (PAPER_SETTINGS)
GRID_K0_LEAK = (5.0, 20.0)
GRID_SIGMA = (0.0, 0.3, 1.0, 3.0)  # 1/s; 0 is the paper's law
GRID_LAMBDA0_LEAK = (1.0, 3.0)  # the paper's two λ0 values


def _leak_key(settings: dict) -> tuple[float, float, float, float]:
    """(κ, λ0, k0, σ) of a leakage_sweep row."""
    return (settings["kappa"], settings["lambda0"], settings["k0"], float(settings.get("sigma", 0.0)))


def _report_leakage(groups, rows, out):
    """Score per (κ, λ0, k0, σ): mean over the disturbances of the tracking error (a fall counts as the
    full error), as the gain sweep's; a heatmap κ × σ per (λ0, k0), and per disturbance PD, the paper's
    law at its best (σ = 0), the best leaky point and the best-scoring setting."""
    prop = [r for r in rows if r["mode"] == "proposed"]
    base = {r["condition"].split("|")[0]: r for r in rows if r["mode"] == "baseline"}
    per = {}
    for r in prop:
        per.setdefault(r["condition"].split("|")[0], {})[_leak_key(r["settings"])] = r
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
    _csv_rows(rows, out / "leakage_sweep.csv")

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


def compensators():
    """Issue 14: every law on the same robots and seeds, under the paper's disturbances. Each law
    runs at its default and over a grid (one vmapped program per law), and the report compares
    each at its best grid point, so no law is handicapped by a bad setting."""
    # Every law and grid point on the undisturbed robot too: a compensator that changes a gait with
    # nothing to compensate fights the policy (the integral law and the DOB do; RL2AC does not),
    # and the report gives what each disturbance's best setting costs there.
    nominal = ("nominal", (D.none(), (0.5, 0.0, 0.0), "heavy_load"))
    conds = []
    for name, (d, command, paper_key) in (nominal,) + tuple(COMPENSATOR_DISTURBANCES.items()):
        s = dict(PAPER_SETTINGS[paper_key])
        conds.append(sweeps.Condition(name, d, command=command, settings=s, modes=COMPENSATOR_MODES))
        # the leaky one-for-all setting (`--rl2ac-settings robust`): over 10 s the paper's law
        # drifts ("K̂ drifts" in RESULTS.md), so a comparison at the paper's durations needs it
        conds.append(sweeps.Condition(f"{name}|rl2ac|robust", d, command=command,
                                      settings=dict(ROBUST_SETTINGS), modes=("proposed",)))
        for kappa, lam in itertools.product(GRID_KAPPA, GRID_LAMBDA0):
            conds.append(sweeps.Condition(f"{name}|rl2ac|k{kappa}|l{lam}", d, command=command,
                                          settings=dict(kappa=kappa, lambda0=lam, k0=20.0), modes=("proposed",)))
            # and fast-starting (heavy_load's FAST_START_19KG), the only RL2AC that carries 19 kg
            conds.append(sweeps.Condition(f"{name}|rl2ac|k{kappa}|l{lam}|fast", d, command=command,
                                          settings=dict(kappa=kappa, lambda0=lam, **FAST_START_19KG),
                                          modes=("proposed",)))
        for law in INTEGRAL_LAWS:
            for ki, tmax, mu in itertools.product(GRID_KI, GRID_TAU_I, GRID_SWING_LEAK[law]):
                leak = {"swing_leak": mu} if len(GRID_SWING_LEAK[law]) > 1 else {}
                conds.append(sweeps.Condition(f"{name}|{law}|ki{ki}|t{tmax}" + (f"|leak{mu:g}" if leak else ""), d,
                                              command=command, law_settings={law: dict(ki=ki, tau_i_max=tmax, **leak)},
                                              modes=(law,)))
        for wc, js in itertools.product(GRID_CUTOFF, GRID_INERTIA_SCALE):
            scale = {"inertia_scale": js} if js != 1.0 else {}  # J_n x 1: the classical observer
            conds.append(sweeps.Condition(f"{name}|dob|wc{wc}" + (f"|j{js:g}" if scale else ""), d, command=command,
                                          law_settings={"dob": dict(cutoff=wc, **scale)}, modes=("dob",)))
    return conds


COMPENSATOR_DISTURBANCES = {  # name: (disturbance, command, the paper's RL2AC settings for it)
    "payload_19kg": (D.payload(19.0), (0.5, 0.0, 0.0), "heavy_load"),
    "payload_10kg": (D.payload(10.0), (0.5, 0.0, 0.0), "heavy_load"),
    "rf_torque": (D.leg_torque("FR"), (0.5, 0.0, 0.0), "leg_torque"),
    # the one leg torque a policy can walk under here (leg_torque's "rf_torque_hip_mirrored")
    "rf_torque_hip_mirrored": (D.leg_torque("FR", RF_TORQUE_HIP_MIRRORED), (0.5, 0.0, 0.0), "leg_torque"),
    "dumbbell_3kg_right": (D.payload(3.0, (0.0, -0.3, 0.0)), (0.5, 0.0, 0.0), "lateral_torque"),
    "sim_to_real_0.2": (D.sim_to_real(), (0.2, 0.0, 0.0), "slow_motion"),
}
COMPENSATOR_MODES = ("baseline", "proposed", "no_composite", "no_forgetting", "ungated", "integral", "integral_now",
                     "dob")
# The integral law referenced to the CENet's q_r (20 ms ahead) and to its reference for now
# (rl2ac_jax/reference.py), each over the same Ki x tau_i,max grid.
INTEGRAL_LAWS = ("integral", "integral_now")
GRID_KI = (25.0, 50.0, 100.0, 200.0, 400.0)  # Nm / (rad s)
GRID_TAU_I = (5.0, 15.0)  # Nm
# 1/s: the integral held in swing (0) and integral_now's default decay (rl2ac_jax/laws.py)
GRID_SWING_LEAK = {"integral": (0.0,), "integral_now": (0.0, laws.INTEGRAL_NOW_SWING_LEAK)}
GRID_CUTOFF = (5.0, 10.0, 20.0, 40.0, 80.0)  # rad/s
# DOB's J_n x: 1 (the mass-matrix diagonal) and 0 (no acceleration term: no stance damping w_c J_n,
# rl2ac_jax/dob.py; RESULTS.md "What slows the DOB")
GRID_INERTIA_SCALE = (1.0, 0.0)


def _report_compensators(groups, rows, out):
    """Per disturbance: each law at its default and at its best grid point (least tracking error)."""
    lines = ["", "| disturbance | law | setting | mean v_x (m/s) [95% CI] | fall rate | tracking error (m/s) |",
             "|---|---|---|---|---:|---:|"]
    best_rows = []
    for name in ("nominal",) + tuple(COMPENSATOR_DISTURBANCES):
        mine = [r for r in rows if r["condition"].split("|")[0] == name]
        if not mine:  # left out by --only
            continue
        for law in ("baseline",) + COMPENSATOR_MODES[1:]:
            default = [r for r in mine if r["condition"] == name and r["mode"] == law]
            grid = _grid_rows(mine, name, {"proposed": "rl2ac"}.get(law, law))
            robust = [r for r in mine if r["condition"] == f"{name}|rl2ac|robust"] if law == "proposed" else []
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
    _csv_rows(rows, out / "compensators.csv")
    lines += ["", "Grids: RL2AC κ × λ0 = " + f"{GRID_KAPPA} × {GRID_LAMBDA0}, each with k0 = 20, Γ0 = 1 and with "
              f"k0 = {FAST_START_19KG['k0']:g}, Γ0 = {FAST_START_19KG['gamma0']:g}, and ROBUST_SETTINGS "
              f"({', '.join(f'{k} {v:g}' for k, v in ROBUST_SETTINGS.items())}); integral Ki × τ_i,max = "
              f"{GRID_KI} × {GRID_TAU_I}, referenced to q_r and to the reference for now (integral_now, also × swing leak "
              f"{GRID_SWING_LEAK['integral_now']} /s); DOB ω_c × J_n scale = {GRID_CUTOFF} × "
              f"{GRID_INERTIA_SCALE} (J_n from the mass matrix)."]
    return lines


# The compared laws: each at the best of its default, its grid (and, for RL2AC, the leaky robust row).
# The ablations are parts of RL2AC, not alternatives to it: the table above has them.
LAW_FAMILIES = {"PD": "baseline", "RL2AC": "proposed", "integral": "integral", "integral_now": "integral_now",
                "DOB": "dob"}


def _law_winners(rows) -> list[str]:
    """Per disturbance: which law tracks best and by how much. Each law at its least-tracking-error
    setting (default, grid, robust); the winner against the runner-up with both 95% CIs on the
    tracking error, and whether they are apart. The pick is made on the robots it is reported on,
    so a margin inside the CIs is no win."""
    lines = []
    for name in COMPENSATOR_DISTURBANCES:
        best = {}
        for family, mode in LAW_FAMILIES.items():
            grid_law = {"proposed": "rl2ac", "baseline": "pd"}.get(mode, mode)
            cand = [r for r in rows if r["mode"] == mode and (r["condition"] == name
                                                              or r["condition"].startswith(f"{name}|{grid_law}|"))]
            if cand:
                best[family] = min(cand, key=lambda r: r["tracking_error"])
        if len(best) < 2:
            continue
        (w, rw), (u, ru) = sorted(best.items(), key=lambda kv: kv[1]["tracking_error"])[:2]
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
    return ["", "Which law wins (least tracking error, each law at its best setting; ablations left out):", "",
            "| disturbance | winner | its tracking error [95% CI] | its v_x, falls | runner-up | its tracking error "
            "[95% CI] | its v_x, falls | margin (m/s) | CIs apart |", "|---|---|---|---|---|---|---|---:|---|"] + lines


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
            twin = by_cond.get(("nominal" + best["condition"][len(name):], best["mode"]))
            if twin is None:
                continue
            setting = ", ".join(f"{k}={v:g}" for k, v in sorted((best["settings"] or {}).items())) or "env defaults"
            lines.append(f"| {name} | {law} | {setting} | {twin['mean_vx']:.3f} [{twin['vx_ci95'][0]:.3f}, "
                         f"{twin['vx_ci95'][1]:.3f}] | {twin['fall_rate']:.2f} | {twin['tracking_error']:.3f} |")
    return lines if len(lines) > 5 else []  # a header with no row says nothing


def _grid_rows(rows, name: str, grid_law: str) -> list[dict]:
    """The rows of one disturbance's grid for one law ("rl2ac", "integral", "integral_now", "dob"), without the
    leaky robust row, which the report shows on its own."""
    return [r for r in rows if r["condition"].startswith(f"{name}|{grid_law}|")
            and not r["condition"].endswith("|robust")]


# ---- running -----------------------------------------------------------------------------------


def _csv_traces(groups, path, key):
    T = groups[0].mean_trace[key].shape[0]
    header = ["t"] + [f"{g.mode}:{g.condition.name}" for g in groups]
    rows = np.column_stack([np.arange(T) * DT] + [g.mean_trace[key] for g in groups])
    io.write_csv(path, header, rows.round(5).tolist())


def _csv_rows(rows, path, extra=()):
    keys = ["condition", "mode", "value", "num_robots", "mean_vx", "vx_ci95", "fall_rate", "tracking_error"] + list(extra)
    io.write_csv(path, keys, [[r[k] for k in keys] for r in rows])


def _fmt(x, digits=3):
    return "—" if x is None else f"{x:.{digits}f}"


def table(rows) -> list[str]:
    lines = ["| condition | mode | robots | mean v_x (m/s) [95% CI] | fall rate | time to fall (s) | tracking error (m/s) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['condition']} | {r['mode']} | {r['num_robots']} | {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, "
            f"{r['vx_ci95'][1]:.3f}] | {r['fall_rate']:.2f} | {_fmt(r['time_to_fall'], 2)} | {r['tracking_error']:.3f} |"
        )
    return lines


def keep_modes(conditions, modes) -> list:
    """The conditions with only `modes` left in each, those left with none dropped: one law's
    grid of a gridded experiment (e.g. compensators' integral_now) without rerunning the others."""
    out = [dataclasses.replace(c, modes=tuple(m for m in c.modes if m in modes)) for c in conditions]
    return [c for c in out if c.modes]


def condition_modes(exp: Experiment) -> list[str]:
    """Every mode an experiment's conditions run, in order (what --keep-modes selects from)."""
    return list(dict.fromkeys(m for c in exp.conditions() for m in c.modes))


def condition_names(exp: Experiment) -> list[str]:
    """The names --only selects from: each condition's name before its first '|', in order."""
    return list(dict.fromkeys(c.name.split("|")[0] for c in exp.conditions()))


# Experiments whose conditions carry their own grid of settings (--rl2ac-settings would flatten it).
GRIDDED = ("compensators", "gain_sweep", "leakage_sweep")
RL2AC_FIELDS = batch.LAW_FIELDS["rl2ac"]


def parse_rl2ac_settings(text: str) -> dict:
    """'kappa=4.5,lambda0=1,k0=5' -> {"kappa": 4.5, ...}; a one-line ValueError on a bad entry.
    The word 'robust' stands for ROBUST_SETTINGS; entries after it override its fields."""
    out = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        if item == "robust":
            out.update(ROBUST_SETTINGS)
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in RL2AC_FIELDS:
            raise ValueError(f"--rl2ac-settings entry {item!r}: write NAME=VALUE with NAME one of "
                             f"{', '.join(RL2AC_FIELDS)}, or the word robust")
        try:
            v = float(value)
        except ValueError:
            raise ValueError(f"--rl2ac-settings entry {item!r}: {value.strip()!r} is not a number") from None
        if not np.isfinite(v) or v < 0 or (key in ("k0", "gamma0", "k_hat_max") and v == 0):
            raise ValueError(f"--rl2ac-settings entry {item!r}: kappa and lambda0 must be >= 0, "
                             "k0, gamma0 and k_hat_max > 0")
        out[key] = v
    if not out:
        raise ValueError(f"--rl2ac-settings {text!r} names no setting (e.g. kappa=4.5,lambda0=1,k0=5)")
    return out


def run_experiment(exp: Experiment, policy, policy_label: str, args) -> dict:
    out = Path(args.out) / exp.name
    seconds = args.seconds if args.seconds is not None else exp.default_seconds
    t0 = time.perf_counter()
    conditions = exp.conditions()
    if getattr(args, "modes", None):  # --modes: every condition that runs "proposed" runs these
        modes = tuple(m.strip() for m in args.modes.split(",") if m.strip())
        conditions = [dataclasses.replace(c, modes=modes) if "proposed" in c.modes else c for c in conditions]
    if getattr(args, "rl2ac_settings", None):  # --rl2ac-settings: RL2AC's settings everywhere
        override = parse_rl2ac_settings(args.rl2ac_settings)
        conditions = [dataclasses.replace(c, settings=dict(override)) for c in conditions]
    if getattr(args, "only", None):  # --only: keep the named conditions (and their grid points)
        wanted = {n.strip() for n in args.only.split(",") if n.strip()}
        conditions = [c for c in conditions if c.name.split("|")[0] in wanted]
    if getattr(args, "keep_modes", None):  # --keep-modes: only these modes (and their grid points)
        conditions = keep_modes(conditions, [m.strip() for m in args.keep_modes.split(",") if m.strip()])
    groups = sweeps.run(conditions, policy, num_robots=args.num_robots, seconds=seconds,
                        seed=args.seed, variant=args.variant, warmup=min(1.0, seconds / 4),
                        max_batch=getattr(args, "max_batch", 8192))
    rows = [sweeps.summary_row(g) for g in groups]
    wall = time.perf_counter() - t0
    settings = {"seconds": seconds, "num_robots": args.num_robots, "seed": args.seed, "variant": args.variant,
                "only": getattr(args, "only", None), "keep_modes": getattr(args, "keep_modes", None),
                "rl2ac_settings": getattr(args, "rl2ac_settings", None),
                "policy": policy_label, "wall_s": round(wall, 2), "paper": exp.paper, "device": io.device_info()}
    payload = {"experiment": exp.name, "rows": rows, "settings": settings}
    io.write_json(out / "results.json", payload)  # before the report: a report's error loses no rollout
    extra = exp.report(groups, rows, out) or []
    md = [f"# {exp.name}: {exp.description}", "", f"Policy: {policy_label}. {args.num_robots} robots per row, "
          f"{seconds:g} s each, seed {args.seed}, on {io.device_label(settings['device'])}." + (f" RL2AC settings {args.rl2ac_settings} (--rl2ac-settings), "
          "not the paper's." if getattr(args, "rl2ac_settings", None) else ""), "", f"Paper: {exp.paper or '—'}", ""] + table(rows) + extra
    io.write_text(out / "table.md", "\n".join(md) + "\n")
    return payload


def _plant(args) -> dict:
    from eval import plant_demo

    return plant_demo.run_demo(args)


def _mechanism(args) -> dict:
    from eval import mechanism

    return mechanism.run(args)


def _tune(args) -> dict:
    from eval import tune

    return tune.main(args)


def _scale(args) -> dict:
    from eval import scale

    return scale.run(args)


REGISTRY: dict[str, Experiment] = {
    e.name: e
    for e in [
        Experiment("plant", "Controller on a toy disturbed plant (no robot, no policy)", run=_plant),
        Experiment("heavy_load", "19 kg payload at [0.5, 0, 0] (Fig. 6-8)", heavy_load, _report_heavy,
                   "qualitative: with RL2AC the robot keeps its height and tracks 0.5 m/s much better (Fig. 6b)"),
        Experiment("payload_sweep", "payload -4..15 kg in 1 kg steps at [0.5, 0, 0] (Fig. 10)", payload_sweep,
                   _report_payload, "baseline degrades quickly above 5 kg; RL2AC visibly better (Fig. 10)"),
        Experiment("stairs_payload", "0.15 m stairs with 4-17 kg payloads (Fig. 9)", stairs_payload, _report_stairs,
                   "largest payload climbed: 11 kg without RL2AC, 14 kg with it", terrain=True),
        Experiment("leg_torque", "[-10.3, 4.82, 5.88] Nm on the RF leg (Fig. 11-14)", leg_torque, _report_leg,
                   "baseline falls after 3.7 s; RL2AC walks at about 0.405 m/s"),
        Experiment("lateral_torque", "3 kg held 0.3 m right of the base (Fig. 15-18)", lateral_torque,
                   _report_lateral, "baseline drifts right; RL2AC walks straight, gait close to original"),
        Experiment("slow_motion", "commands 0.1-0.3 m/s under a sim-to-real gap (Fig. 19-21)", slow_motion,
                   _report_slow, "hardware, command 0.2 m/s: 0.040 (baseline) vs 0.127 m/s (RL2AC)"),
        # 8 s: a robot spawned at its 8 m tile's centre stays on it (4 m at 0.5 m/s); the next
        # tile's noise does not meet this one's at the seam, a step of up to 2x the amplitude
        Experiment("terrains", "six terrains, plane to shrubs, at [0.5, 0, 0] (Fig. 22)", terrains, _report_terrains,
                   "21.38% better tracking on average; velocity drop 30.1% (RL2AC) vs 43.4% (baseline)",
                   terrain=True, default_seconds=8.0),
        Experiment("mechanism", "what a - q encodes: tau_e vs J^T F per joint and phase (Fig. 2-3), Eq. (7) fits",
                   run=_mechanism, default_seconds=6.0,
                   paper="qualitative: normalized Kp(a - q) approximates normalized J^T F in stance (Fig. 3)"),
        Experiment("compensators", "every 1 kHz law (RL2AC, its ablations, integral, DOB) under five disturbances, "
                   "each tuned on a grid", compensators, _report_compensators, "not in the paper"),
        Experiment("gain_sweep", "κ x λ0 x k0 grid under three disturbances (sensitivity, robust default)",
                   gain_sweep, _report_gains, "not in the paper"),
        Experiment("leakage_sweep", "κ x λ0 x k0 x leakage σ grid over 10 s, undisturbed and under three disturbances "
                   "(K̂ drift, a robust leaky default)", leakage_sweep, _report_leakage, "not in the paper"),
        Experiment("tune", "κ, λ0, k0, Γ0 tuned by gradient of a disturbed rollout (--disturbance), vs the grid "
                   "and the paper on held-out robots", run=_tune, default_seconds=5.0, paper="not in the paper"),
        Experiment("scale", "the paper's settings on every snapshot of one training run (--checkpoints DIR): "
                   "19 kg, 0-15 kg, the RF-leg torque, the lateral dumbbell, 0.2 m/s; Proposed - Baseline paired",
                   run=_scale, paper="not in the paper"),
    ]
}
