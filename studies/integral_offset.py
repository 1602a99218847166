"""Benchmark: does the integral law overshoot the command because it removes the steady PD error?
(MJX, CPU, about 2 minutes)

    python -m studies.integral_offset --num-robots 4 --seconds 4 --out benchmarks/out/integral_offset.json

Undisturbed, the integral law walks faster than commanded (RESULTS.md, compensators). This runs
PD and the integral law at its default on the same robots and prints, for the first robot after
the first second, the mean PD error a - q per joint, the mean trunk height and v_x of all robots.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import policies, sweeps


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    num_robots: int = 4
    seconds: float = 4.0
    warmup: float = 1.0  # seconds left out of the means
    seed: int = 0
    out: str = "benchmarks/out/integral_offset.json"


def main(args: Args) -> dict:
    if args.num_robots < 1 or not args.seconds > args.warmup >= 0:
        raise SystemExit(f"error: need --num-robots >= 1 and --seconds > --warmup >= 0 "
                         f"(got {args.num_robots}, {args.seconds}, {args.warmup})")
    policy, label = policies.resolve(args.checkpoint)
    cond = sweeps.Condition("nominal", D.none(), modes=("baseline", "integral"))
    groups = sweeps.run([cond], policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed,
                        progress=False)
    rows = []
    for g in groups:
        s = g.sample
        t0 = int(round(args.warmup / (args.seconds / s["q"].shape[0])))
        row = {"mode": g.mode,
               "mean_vx": float(np.mean(g.per_robot["mean_vx"])),
               "robot0_a_minus_q": np.asarray(s["a"][t0:] - s["q"][t0:]).mean(0).round(4).tolist(),  # [12] rad
               "robot0_trunk_z": float(np.asarray(s["pos"][t0:, 2]).mean())}
        rows.append(row)
        print(f"{g.mode:9s} v_x {row['mean_vx']:.3f}  trunk z {row['robot0_trunk_z']:.3f} m  mean a - q "
              + " ".join(f"{x:+.3f}" for x in row["robot0_a_minus_q"]))
    d = np.abs(np.subtract(rows[1]["robot0_a_minus_q"], rows[0]["robot0_a_minus_q"]))
    print(f"largest change of the mean a - q: {d.max():.3f} rad (joint {int(d.argmax())})")
    payload = {"rows": rows, "max_change_a_minus_q": float(d.max()), "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
