"""The paper's experiments (Sections VI-VII): each one's conditions and its report.

heavy_load (Fig. 6-8), payload_sweep (Fig. 10), leg_torque (Fig. 11-14), lateral_torque
(Fig. 15-18), stairs_payload (Fig. 9), terrains (Fig. 22) and slow_motion (Fig. 19-21). An
experiment's conditions function returns its Conditions (eval/sweeps.py); its report
(groups, rows, out) draws the paper's figures into out and returns extra lines for table.md.
The disturbances and constants are eval/conditions.py's; eval/registry.py names the experiments.
"""

from __future__ import annotations

import numpy as np

from envs.a1 import disturbance as disturbance_lib
from eval import conditions, plots, sweeps, tables
from eval.conditions import (DT, FAST_START_19KG, FIG22_ORDER, LEG_TORQUE_ONSET, SLOW_COMMANDS, STAIRS,
                             PAPER_SETTINGS)
from eval.sweeps import Condition

def _nominal(command=(0.5, 0.0, 0.0), name="nominal"):
    return Condition(name, conditions.disturbance("none"), command=command, modes=("original",))


def heavy_load():
    s = PAPER_SETTINGS["heavy_load"]
    # The paper gives κ, λ0 and k0 but not Γ(0); with Γ0 = 1 K̂ rises over about a second and the
    # shipped policy falls at 0.3 s in both modes. FAST_START_19KG starts Γ just below a larger
    # bound (not the paper's setting; studies/heavy_load_fast_start.py, RESULTS.md). Its
    # Baseline is payload_19kg's (PD does not depend on RL2AC's settings): Proposed only.
    return [_nominal(), Condition("payload_19kg", conditions.disturbance("payload_19kg"), settings=s, value=19.0),
            Condition("payload_19kg_fast_start", conditions.disturbance("payload_19kg"), settings={**s, **FAST_START_19KG},
                             modes=("proposed",), value=19.0)]


def _report_heavy(groups, rows, out):
    plots.velocity_vs_time(groups, DT, out / "velocity.png", "Heavy load 19 kg (Fig. 6b)", command=0.5)
    plots.gait_diagram(groups, DT, out / "gait.png", "Gait with heavy load (Fig. 7)")
    plots.joint_traces([g for g in groups if g.mode == "proposed"], "k_hat", DT, out / "gains_FR.png",
                       "Gain change of the FR leg (Fig. 8)", "K_hat", joints=range(3))
    tables.csv_traces(groups, out / "velocity.csv", "vx")
    return []


def payload_sweep():
    s = PAPER_SETTINGS["heavy_load"]
    # The paper sweeps -5..15 kg; our trunk is 4.713 kg, so -5 kg would leave it a negative mass:
    # the sweep starts at -4 kg.
    return [_nominal()] + [
        Condition(f"payload_{m:+d}kg", disturbance_lib.payload(float(m)), settings=s, value=float(m)) for m in range(-4, 16)
    ]


def _report_payload(groups, rows, out):
    plots.series(rows, "payload (kg)", out / "vx_vs_payload.png", "Actual v_x with payloads (Fig. 10)")
    tables.csv_rows(rows, out / "vx_vs_payload.csv")
    return []


def leg_torque():
    s = PAPER_SETTINGS["leg_torque"]
    # From the reset, and from 1 s on, when the robot is walking (the paper does not say which).
    # And with the hip part mirrored (+10.3 Nm): the paper describes an inward movement of the RF
    # leg; on our FR (hip axis +x) -10.3 Nm swings the foot outward (studies/leg_torque_variants.py).
    return [_nominal(), Condition("rf_torque", conditions.disturbance("rf_torque"), settings=s),
            Condition("rf_torque_from_1s", disturbance_lib.leg_torque("FR", onset=LEG_TORQUE_ONSET), settings=s),
            Condition("rf_torque_hip_mirrored", conditions.disturbance("rf_torque_hip_mirrored"), settings=s)]


def _report_leg(groups, rows, out):
    plots.velocity_vs_time(groups, DT, out / "velocity.png", "Torque disturbance on the RF leg (Fig. 11b)", command=0.5)
    plots.gravity_projection(groups, DT, out / "gravity.png", "Gravity projection (Fig. 12)")
    prop = [g for g in groups if g.mode == "proposed"]
    plots.joint_traces(prop, "tau_comp", DT, out / "compensation_FR.png", "Torque estimation, RF leg (Fig. 13)", "Nm", joints=range(3))
    plots.joint_traces(prop, "k_hat", DT, out / "gains.png", "Gain change, all joints (Fig. 14)", "K_hat")
    tables.csv_traces(groups, out / "velocity.csv", "vx")
    return []


def lateral_torque():
    s = PAPER_SETTINGS["lateral_torque"]
    # "a 3 kg dumbbell on the right side of the shelf about 0.3 m away from its base origin".
    return [_nominal(), Condition("dumbbell_3kg_right", conditions.disturbance("dumbbell_3kg_right"), settings=s)]


def _report_lateral(groups, rows, out):
    plots.paths(groups, out / "path.png", "Robot path with a lateral torque (Fig. 15)")
    prop = [g for g in groups if g.mode == "proposed"]
    plots.joint_traces(prop, "k_hat", DT, out / "gains.png", "Gain change with lateral torque (Fig. 16)", "K_hat")
    plots.joint_traces(groups, "q_minus_qr", DT, out / "q_minus_qr.png", "q - q_r tracking (Fig. 17)", "rad")
    tables.csv_rows(rows, out / "gait.csv", extra=("lateral_deviation", "yaw_drift", "gait_frequency", "joint_amplitude"))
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


def stairs_payload():
    s = PAPER_SETTINGS["stairs_payload"]
    return [Condition(f"stairs_{m}kg", disturbance_lib.payload(float(m)), settings=s, value=float(m), terrain=STAIRS)
            for m in range(4, 18)]


def _largest_climbed(rows, mode, rate=0.5):
    ok = [r["value"] for r in rows if r["mode"] == mode and r["climb_rate"] >= rate]
    return max(ok) if ok else None


def _report_stairs(groups, rows, out):
    plots.series(rows, "payload (kg)", out / "climb_rate.png", "Climbing 0.15 m stairs with payloads (Fig. 9)",
                 metric="climb_rate", ylabel=f"fraction that rose {sweeps.CLIMB_HEIGHT} m")
    tables.csv_rows(rows, out / "stairs.csv", extra=("height_gain", "climb_rate"))
    base, prop = _largest_climbed(rows, "baseline"), _largest_climbed(rows, "proposed")
    return ["", f"Largest payload climbed by at least half the robots: baseline {base} kg, RL2AC {prop} kg "
                "(paper: 11 kg without RL2AC, 14 kg with it)."]


def terrains():
    s = PAPER_SETTINGS["terrains"]
    return [Condition(t, conditions.disturbance("none"), settings=s, value=float(i), terrain=("fig22", t, 0))
            for i, t in enumerate(FIG22_ORDER)]


def _report_terrains(groups, rows, out):
    plots.series(rows, "terrain (0 plane ... 5 shrubs)", out / "terrains.png",
                 "Velocity on the Fig. 22 terrain stand-ins", reference=([0, 5], [0.5, 0.5]))
    tables.csv_rows(rows, out / "terrains.csv")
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


def slow_motion():
    s = PAPER_SETTINGS["slow_motion"]
    gap = conditions.disturbance("sim_to_real")
    conds = []
    for v in SLOW_COMMANDS:
        cmd = (float(v), 0.0, 0.0)
        conds.append(Condition(f"cmd_{v:.2f}", gap, command=cmd, settings=s, value=float(v),
                                      modes=("original", "baseline", "proposed")))
    return conds


def _report_slow(groups, rows, out):
    ref = (list(SLOW_COMMANDS), list(SLOW_COMMANDS))
    plots.series([r for r in rows if r["mode"] != "original"], "command v_x (m/s)", out / "slow_motion.png",
                 "Slow motion under a sim-to-real gap (Fig. 21)", reference=ref)
    at02 = [g for g in groups if g.condition.name == "cmd_0.20"]
    plots.velocity_vs_time(at02, DT, out / "velocity_0.20.png", "Command 0.2 m/s (Fig. 19)", command=0.2)
    tables.csv_rows(rows, out / "slow_motion.csv")
    return []


# name: conditions function, for the tools that take an experiment's own conditions (eval/tune/, eval/scale.py)
CONDITIONS = {"heavy_load": heavy_load, "payload_sweep": payload_sweep, "leg_torque": leg_torque,
              "lateral_torque": lateral_torque, "stairs_payload": stairs_payload, "terrains": terrains,
              "slow_motion": slow_motion}
