"""Benchmark: does RL2AC's K̂ settle, or drift until the robot falls? (MJX, CPU, minutes)

    python -m studies.k_hat_drift --num-robots 32 --seconds 20 --out benchmarks/out/k_hat_drift.json

Eq. (12) integrates K̂ by Γ φ (s + κ ε) with no leakage on K̂ itself: Eq. (14)'s forgetting bounds
Γ, not K̂. If φ (s + κ ε) keeps a nonzero mean (a q_r that leads q by a policy step, an ε that cannot vanish), K̂
grows for as long as the rollout runs. At 4 s the sweeps saw no harm; at the paper's 10 s the
lateral-torque robots with RL2AC fell more than without it (RESULTS.md). This runs RL2AC for
longer than the paper's rollouts, with and without a disturbance, and reports the robots alive
and the mean |K̂| over the 12 joints every `--every` seconds, so a drift and the falls it brings
show against time.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import policies, sweeps
from eval.experiments import RF_TORQUE_HIP_MIRRORED
from rl2ac_jax import controller as ctrl

SETTINGS = {  # name: RL2AC (κ, λ0, k0, Γ0)
    "lateral_paper": dict(kappa=4.5, lambda0=1.0, k0=20.0),  # Section VII-A
    "heavy_paper": dict(kappa=1.2, lambda0=3.0, k0=20.0),  # Section VI-A
    "robust_default": dict(kappa=4.5, lambda0=1.0, k0=5.0),  # the 4 s gain sweep's (not ROBUST_SETTINGS)
    "fast_start": dict(kappa=1.2, lambda0=3.0, k0=200.0, gamma0=196.0),  # what catches 19 kg (RESULTS.md)
    # The same with K_hat projected onto |K_hat| <= k_hat_max (controller.Params; default 1000):
    "lateral_paper_kmax5": dict(kappa=4.5, lambda0=1.0, k0=20.0, k_hat_max=5.0),
    "fast_start_kmax30": dict(kappa=1.2, lambda0=3.0, k0=200.0, gamma0=196.0, k_hat_max=30.0),
    # ... and with K_hat leaking at sigma 1/s (sigma-modification, controller.Params.sigma):
    "lateral_paper_sigma0.3": dict(kappa=4.5, lambda0=1.0, k0=20.0, sigma=0.3),
    "lateral_paper_sigma1": dict(kappa=4.5, lambda0=1.0, k0=20.0, sigma=1.0),
    "fast_start_sigma0.3": dict(kappa=1.2, lambda0=3.0, k0=200.0, gamma0=196.0, sigma=0.3),
    "heavy_paper_sigma0.3": dict(ctrl.ROBUST_SETTINGS),  # (1.2, 3, 20), sigma 0.3: --rl2ac-settings robust
}
DEFAULT_SETTINGS = ("lateral_paper", "heavy_paper", "robust_default")

DISTURBANCES = {  # name: (disturbance, command)
    "none": (D.none(), (0.5, 0.0, 0.0)),
    "dumbbell_3kg_right": (D.payload(3.0, (0.0, -0.3, 0.0)), (0.5, 0.0, 0.0)),
    "sim_to_real_0.2": (D.sim_to_real(), (0.2, 0.0, 0.0)),
    "19kg": (D.payload(19.0), (0.5, 0.0, 0.0)),
    # leg_torque's one RF torque a policy walks under (eval/experiments.py); the rows then also
    # give the FR leg's K_hat and mean compensation beside the torque they must cancel.
    "rf_torque_hip_mirrored": (D.leg_torque("FR", RF_TORQUE_HIP_MIRRORED), (0.5, 0.0, 0.0)),
}
DEFAULT_DISTURBANCES = ("none", "dumbbell_3kg_right", "sim_to_real_0.2")


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    disturbances: tuple[str, ...] = DEFAULT_DISTURBANCES
    settings: tuple[str, ...] = DEFAULT_SETTINGS
    num_robots: int = 32
    seconds: float = 20.0
    every: float = 2.0  # seconds between the reported samples
    seed: int = 0
    out: str = "benchmarks/out/k_hat_drift.json"


def _pick(names, table, what):
    bad = [n for n in names if n not in table]
    if bad or not names:
        raise SystemExit(f"error: unknown {what} {bad[0] if bad else ''!r}; choose from: {', '.join(table)}")


def main(args: Args) -> dict:
    if args.num_robots < 1 or not args.seconds > 1.0 or not 0 < args.every <= args.seconds:
        raise SystemExit(f"error: need --num-robots >= 1, --seconds > 1 and 0 < --every <= --seconds "
                         f"(got {args.num_robots}, {args.seconds}, {args.every})")
    _pick(args.disturbances, DISTURBANCES, "disturbance")
    _pick(args.settings, SETTINGS, "setting")
    policy, label = policies.resolve(args.checkpoint)
    conds = []
    for name in args.disturbances:
        d, command = DISTURBANCES[name]
        conds.append(sweeps.Condition(f"{name}|pd", d, command=command, modes=("baseline",)))
        conds += [sweeps.Condition(f"{name}|{s}", d, command=command, settings=SETTINGS[s], modes=("proposed",))
                  for s in args.settings]
    groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed)
    T = len(groups[0].mean_trace["alive"])
    dt = args.seconds / T  # the policy step
    idx = [min(T - 1, int(round(t / dt)) - 1) for t in np.arange(args.every, args.seconds + 1e-9, args.every)]
    times = [round((i + 1) * dt, 3) for i in idx]
    rows = []
    for g in groups:
        r = sweeps.summary_row(g)
        k_abs = np.abs(g.mean_trace["k_hat"])  # [T, 12]: |mean over robots| per joint
        r["t"] = times
        r["alive"] = [float(g.mean_trace["alive"][i]) for i in idx]
        r["k_hat_abs_mean"] = [float(k_abs[i].mean()) for i in idx]
        r["k_hat_abs_max"] = [float(k_abs[i].max()) for i in idx]
        r.update(_per_joint(g, dt))
        rows.append(r)
        print(f"{r['condition']:34s} vx {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}] "
              f"falls {r['fall_rate']:.2f}")
        print("    t      " + " ".join(f"{t:6.1f}" for t in times))
        print("    alive  " + " ".join(f"{a:6.2f}" for a in r["alive"]))
        print("    |K| mn " + " ".join(f"{k:6.2f}" for k in r["k_hat_abs_mean"]))
        print("    |K| mx " + " ".join(f"{k:6.2f}" for k in r["k_hat_abs_max"]))
        tau_d = np.asarray(r["disturbance_torque"])
        if np.any(tau_d) and r["sample_robot_fell"]:
            print("    (robot 0, whose record gives stance, |phi| and the stance mean, fell)")
        for j in np.flatnonzero(tau_d):  # the disturbed joints: what RL2AC gives against what it must
            print(f"    joint {j:2d}: tau_d {tau_d[j]:+6.2f} Nm, mean comp {r['tau_comp_mean'][j]:+6.2f} Nm "
                  f"(stance {r['tau_comp_stance_mean'][j]:+6.2f}), K_hat end {r['k_hat_end'][j]:+7.2f} Nm/rad, "
                  f"|phi| {r['phi_abs_mean'][j]:.3f} rad, stance {r['stance_fraction'][j]:.2f}")
    payload = {"rows": rows, "rl2ac_settings": SETTINGS, "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    plot(payload, str(Path(args.out).with_suffix(".png")))
    return payload


def _per_joint(g, dt: float, warmup: float = 1.0) -> dict:
    """Per joint [12], after the warm-up: the disturbance torque to cancel, RL2AC's mean
    compensation (over robots and time, swing included: the gate gives 0 there), the mean over
    stance only, the final mean K_hat, and, from the first robot's record, the mean |phi| =
    |a - q_ref| and the stance fraction (Eq. 15: comp = stance * K_hat * phi), with whether that
    robot fell."""
    t0 = int(round(warmup / dt))
    tau_d = np.asarray(g.condition.disturbance.joint_torque, np.float64)  # [12]
    comp = np.asarray(g.mean_trace["tau_comp"][t0:], np.float64)  # [T', 12]
    s = g.sample
    leg_contact = np.asarray(s["contact"][t0:], np.float64)  # [T', 4]
    stance = np.repeat(leg_contact, 3, axis=-1)  # [T', 12]: a leg's three joints
    comp0 = np.asarray(s["tau_comp"][t0:], np.float64)
    phi = np.abs(np.asarray(s["a"][t0:], np.float64) - np.asarray(s["q_ref"][t0:], np.float64))
    frac = stance.mean(0)
    return {
        "disturbance_torque": tau_d.tolist(),
        "tau_comp_mean": comp.mean(0).tolist(),
        "tau_comp_stance_mean": ((comp0 * stance).sum(0) / np.maximum(stance.sum(0), 1)).tolist(),
        "k_hat_end": np.asarray(g.mean_trace["k_hat"][-1], np.float64).reshape(-1)[:12].tolist(),
        "phi_abs_mean": phi.mean(0).tolist(),
        "stance_fraction": frac.tolist(),
        # the stance mean, |phi| and stance fraction are robot 0's: a robot that fell early says little
        "sample_robot_fell": bool(np.asarray(g.per_robot["fell"])[0]) if "fell" in g.per_robot else None,
    }


def plot(payload: dict, path: str) -> None:
    """Robots alive and mean |K̂| against time: one column per disturbance, one line per setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dists = list(dict.fromkeys(r["condition"].split("|")[0] for r in payload["rows"]))
    fig, axes = plt.subplots(2, len(dists), figsize=(3.6 * len(dists), 5.0), sharex=True, squeeze=False)
    for j, d in enumerate(dists):
        for r in (r for r in payload["rows"] if r["condition"].split("|")[0] == d):
            name = r["condition"].split("|")[1]
            style = dict(color="k", ls="--") if name == "pd" else {}
            axes[0, j].plot(r["t"], r["alive"], marker=".", label=name, **style)
            if name != "pd":
                axes[1, j].plot(r["t"], r["k_hat_abs_mean"], marker=".", label=name)
        axes[0, j].set(title=d, ylim=(-0.02, 1.02))
        axes[1, j].set(xlabel="t (s)")
    axes[0, 0].set(ylabel="robots alive")
    axes[1, 0].set(ylabel="|K̂| of the robot mean,\nmean of 12 joints (Nm/rad)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    main(tyro.cli(Args))
