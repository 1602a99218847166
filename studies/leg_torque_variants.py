"""Benchmark: which part of the paper's RF-leg torque (Section VI-B) fells the shipped policy (MJX, CPU, minutes).

    python -m studies.leg_torque_variants --num-robots 32 --seconds 4 --out benchmarks/out/leg_torque_variants.json

The paper adds [-10.3, 4.82, 5.88] Nm to the RF leg's (hip, thigh, calf) and reports an "unnatural
inward movement of RF leg". On our FR leg (hip axis +x, as in the URDF), -10.3 Nm about the hip
swings the foot outward, so this runs, Baseline (PD) and Proposed (RL2AC, the paper's leg-torque
setting) on the same robots: the hip part alone, the thigh and calf parts alone, and the torque
with its hip part mirrored (+10.3 Nm, inward on our FR). Rows are `python -m eval`'s.
"""

from __future__ import annotations

import dataclasses

import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import policies, sweeps
from rl2ac_jax.controller import PAPER_SETTINGS

HIP, THIGH, CALF = D.RF_LEG_TORQUE
VARIANTS = {  # name: FR (hip, thigh, calf) torque, Nm
    "paper": (HIP, THIGH, CALF),
    "hip_mirrored": (-HIP, THIGH, CALF),
    "hip_only": (HIP, 0.0, 0.0),
    "thigh_calf_only": (0.0, THIGH, CALF),
}


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    num_robots: int = 32
    seconds: float = 4.0
    seed: int = 0
    out: str = "benchmarks/out/leg_torque_variants.json"


def main(args: Args) -> dict:
    if args.num_robots < 1 or not args.seconds > 1.0:
        raise SystemExit(f"error: --num-robots must be >= 1 and --seconds > 1 (got {args.num_robots}, {args.seconds})")
    policy, label = policies.resolve(args.checkpoint)
    s = dict(PAPER_SETTINGS["leg_torque"])
    conds = [sweeps.Condition(name, D.leg_torque("FR", tau), settings=s) for name, tau in VARIANTS.items()]
    groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed, warmup=1.0)
    rows = [sweeps.summary_row(g) for g in groups]
    for r in rows:
        ttf = "—" if r["time_to_fall"] is None else f"{r['time_to_fall']:.2f} s"
        print(f"{r['condition']:16s} {r['mode']:9s} vx {r['mean_vx']:.3f}  falls {r['fall_rate']:.2f}  at {ttf}")
    payload = {"rows": rows, "variants": VARIANTS, "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label, rl2ac=s)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
