"""Benchmark: does RL2AC's K̂ settle, or drift until the robot falls? (MJX, CPU, minutes)

    python -m benchmarks.k_hat_drift --num-robots 32 --seconds 20 --out benchmarks/out/k_hat_drift.json

Eq. (12) integrates K̂ by Γ φ (s + κ ε) with no leakage on K̂ itself: Eq. (14)'s forgetting bounds
Γ, not K̂. If φ (s + κ ε) keeps a nonzero mean (a q_r that lags q, an ε that cannot vanish), K̂
grows for as long as the rollout runs. At 4 s the sweeps saw no harm; at the paper's 10 s the
lateral-torque robots with RL2AC fell more than without it (RESULTS.md). This runs RL2AC for
longer than the paper's rollouts, with and without a disturbance, and reports the robots alive
and the mean |K̂| over the 12 joints every `--every` seconds, so a drift and the falls it brings
show against time.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import policies, sweeps

SETTINGS = {  # name: RL2AC (κ, λ0, k0, Γ0)
    "lateral_paper": dict(kappa=4.5, lambda0=1.0, k0=20.0),  # Section VII-A
    "heavy_paper": dict(kappa=1.2, lambda0=3.0, k0=20.0),  # Section VI-A
    "robust_default": dict(kappa=4.5, lambda0=1.0, k0=5.0),  # the gain sweep's (RESULTS.md)
}

DISTURBANCES = {  # name: (disturbance, command)
    "none": (D.none(), (0.5, 0.0, 0.0)),
    "dumbbell_3kg_right": (D.payload(3.0, (0.0, -0.3, 0.0)), (0.5, 0.0, 0.0)),
    "sim_to_real_0.2": (D.sim_to_real(), (0.2, 0.0, 0.0)),
}


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    disturbances: tuple[str, ...] = tuple(DISTURBANCES)
    settings: tuple[str, ...] = tuple(SETTINGS)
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
        rows.append(r)
        print(f"{r['condition']:34s} vx {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}] "
              f"falls {r['fall_rate']:.2f}")
        print("    t      " + " ".join(f"{t:6.1f}" for t in times))
        print("    alive  " + " ".join(f"{a:6.2f}" for a in r["alive"]))
        print("    |K| mn " + " ".join(f"{k:6.2f}" for k in r["k_hat_abs_mean"]))
        print("    |K| mx " + " ".join(f"{k:6.2f}" for k in r["k_hat_abs_max"]))
    payload = {"rows": rows, "rl2ac_settings": SETTINGS, "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
