"""Benchmark: is the q_r lead what makes the integral law and the DOB change the undisturbed gait?
(MJX, CPU, about 15 minutes at the defaults)

    python -m studies.reference_now --num-robots 16 --seconds 10 --out benchmarks/out/reference_now.json

Undisturbed, the integral law walks faster than commanded and the DOB slower (RESULTS.md,
compensators). The CENet's q_r is the joint position expected at the *next* policy step, so on a
stance leg q_r - q is biased in the direction of travel. "integral_now" and "dob_now" reference
the same laws to the straight line between the last two predictions, the reference for now
(rl2ac_jax/reference.py). This runs PD and the four laws at their defaults on the same robots,
undisturbed and under the compensators experiment's disturbances the policy walks under, and
prints, per row, v_x [95% CI], fall rate, tracking error and, for the first robot after the first
second, the mean compensation torque on each stance thigh and calf (FR, FL, RR, RL).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import experiments, policies, sweeps
from rl2ac_jax.controller import PAPER_SETTINGS

MODES = ("baseline", "integral", "integral_now", "dob", "dob_now")
DISTURBANCES = ("payload_10kg", "rf_torque_hip_mirrored", "dumbbell_3kg_right", "sim_to_real_0.2")


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    num_robots: int = 16
    seconds: float = 10.0
    warmup: float = 1.0  # seconds left out of the means
    seed: int = 0
    only: str | None = None  # comma-separated subset of nominal + DISTURBANCES
    modes: str | None = None  # comma-separated subset of MODES
    out: str = "benchmarks/out/reference_now.json"


# nominal + the compensators experiment's disturbances: name -> (disturbance, command, PAPER_SETTINGS key)
TABLE = {"nominal": (D.none(), (0.5, 0.0, 0.0), "heavy_load"), **experiments.COMPENSATOR_DISTURBANCES}


def stance_torque(g: sweeps.Group, seconds: float, warmup: float) -> list[float]:
    """Mean tau_comp [12] of robot 0 over its stance samples after the warm-up (s), Nm."""
    warmup_steps = int(round(warmup / (seconds / g.sample["q"].shape[0])))
    tau = np.asarray(g.sample["tau_comp"][warmup_steps:])  # [T, 12]
    stance = np.repeat(np.asarray(g.sample["contact"][warmup_steps:]) > 0.5, 3, axis=1)  # [T, 12]
    n = np.maximum(stance.sum(0), 1)
    return ((tau * stance).sum(0) / n).round(3).tolist()


def main(args: Args) -> dict:
    names = ("nominal",) + DISTURBANCES
    keep = names if args.only is None else tuple(s.strip() for s in args.only.split(","))
    modes = MODES if args.modes is None else tuple(s.strip() for s in args.modes.split(","))
    bad = sorted(set(keep) - set(names)) + sorted(set(modes) - set(MODES))
    if bad or args.num_robots < 1 or not args.seconds > args.warmup >= 0:
        raise SystemExit(f"error: need --only within {names} and --modes within {MODES} (got {bad}), "
                         f"--num-robots >= 1 and --seconds > --warmup >= 0 "
                         f"(got {args.num_robots}, {args.seconds}, {args.warmup})")
    policy, label = policies.resolve(args.checkpoint)
    conds = [sweeps.Condition(n, TABLE[n][0], command=TABLE[n][1], settings=dict(PAPER_SETTINGS[TABLE[n][2]]),
                              modes=modes) for n in keep]
    groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed,
                        warmup=args.warmup, progress=False)
    rows = []
    for g in groups:
        r = sweeps.summary_row(g)
        r["robot0_stance_tau_comp"] = stance_torque(g, args.seconds, args.warmup)
        rows.append(r)
        legs = np.asarray(r["robot0_stance_tau_comp"]).reshape(4, 3)[:, 1:]  # thigh, calf per leg
        print(f"{r['condition']:24s} {r['mode']:13s} v_x {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, "
              f"{r['vx_ci95'][1]:.3f}]  falls {r['fall_rate']:.2f}  track {r['tracking_error']:.3f}  "
              "stance tau_comp (thigh, calf) " + " ".join(f"{t:+.2f},{c:+.2f}" for t, c in legs))
    payload = {"rows": rows, "modes": modes, "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
