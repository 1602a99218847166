"""Benchmark: does a faster-starting RL2AC catch the 19 kg payload before the legs fold? (MJX, CPU, minutes)

    python -m studies.heavy_load_fast_start --num-robots 16 --seconds 3 --out benchmarks/out/heavy_load_fast_start.json

Under 19 kg (Section VI-A) the shipped policy falls at about 0.3 s with and without RL2AC, while
K̂ rises over about a second (RESULTS.md). K̂'s rate is Γ φ (s + κ ε) (Eq. 12), and Γ starts at Γ0
(1 by default) and is bounded by k0 (Eq. 14). This runs Baseline and RL2AC on the same robots with
Γ0 raised to just below k0 (Eq. 14 needs ‖Γ0‖ < k0; adaptation near full rate from the first substep), with larger k0 and κ, at 19 kg
and at 13 kg (where this policy falls half the time without RL2AC); `--disturbances none rf_torque
dumbbell_3kg_right sim_to_real_0.2` asks what the same settings do elsewhere.
"""

from __future__ import annotations

import dataclasses

import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import policies, sweeps

SETTINGS = {  # name: RL2AC (κ, λ0, k0, Γ0)
    "paper": dict(kappa=1.2, lambda0=3.0, k0=20.0, gamma0=1.0),  # Section VI-A's heavy-load setting
    "gamma0_19": dict(kappa=1.2, lambda0=3.0, k0=20.0, gamma0=19.0),
    "k0_50_gamma0_49": dict(kappa=1.2, lambda0=3.0, k0=50.0, gamma0=49.0),
    "kappa10_k0_50_gamma0_49": dict(kappa=10.0, lambda0=3.0, k0=50.0, gamma0=49.0),
    "k0_100_gamma0_98": dict(kappa=1.2, lambda0=3.0, k0=100.0, gamma0=98.0),
    "k0_200_gamma0_196": dict(kappa=1.2, lambda0=3.0, k0=200.0, gamma0=196.0),
}


DISTURBANCES = {  # name: (disturbance, command); --disturbances picks from these
    "13kg": (D.payload(13.0), (0.5, 0.0, 0.0)),
    "19kg": (D.payload(19.0), (0.5, 0.0, 0.0)),
    "none": (D.none(), (0.5, 0.0, 0.0)),  # does the fast start change the undisturbed gait?
    "rf_torque": (D.leg_torque("FR"), (0.5, 0.0, 0.0)),
    "dumbbell_3kg_right": (D.payload(3.0, (0.0, -0.3, 0.0)), (0.5, 0.0, 0.0)),
    "sim_to_real_0.2": (D.sim_to_real(), (0.2, 0.0, 0.0)),
}


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    disturbances: tuple[str, ...] = ("13kg", "19kg")
    num_robots: int = 16
    seconds: float = 3.0
    seed: int = 0
    out: str = "benchmarks/out/heavy_load_fast_start.json"


def main(args: Args) -> dict:
    if args.num_robots < 1 or not args.seconds > 0.5:
        raise SystemExit(f"error: --num-robots must be >= 1 and --seconds > 0.5 (got {args.num_robots}, {args.seconds})")
    bad = [d for d in args.disturbances if d not in DISTURBANCES]
    if bad or not args.disturbances:
        raise SystemExit(f"error: unknown disturbance {bad[0] if bad else ''!r}; choose from: {', '.join(DISTURBANCES)}")
    policy, label = policies.resolve(args.checkpoint)
    conds = []
    for name in args.disturbances:
        d, command = DISTURBANCES[name]
        conds.append(sweeps.Condition(f"{name}|pd", d, command=command, modes=("baseline",)))
        conds += [sweeps.Condition(f"{name}|{sname}", d, command=command, settings=s, modes=("proposed",))
                  for sname, s in SETTINGS.items()]
    groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed,
                        warmup=min(1.0, args.seconds / 4))
    rows = [sweeps.summary_row(g) for g in groups]
    for r in rows:
        ttf = "—" if r["time_to_fall"] is None else f"{r['time_to_fall']:.2f} s"
        print(f"{r['condition']:28s} vx {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}]  "
              f"falls {r['fall_rate']:.2f}  at {ttf}")
    payload = {"rows": rows, "rl2ac_settings": SETTINGS, "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
