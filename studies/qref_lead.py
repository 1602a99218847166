"""Benchmark: what q_r - q is in undisturbed stance, the error the integral law and the DOB act on (MJX, CPU, minutes).

    python -m studies.qref_lead --num-robots 8 --seconds 4 --out benchmarks/out/qref_lead.json

The integral law (rl2ac_jax/integral.py) integrates q_ref - q in stance, and the DOB subtracts
Kp (a - q_ref) from the measured torque; both assume q_ref - q is zero where the policy knows the
world. The CENet's q_r is the joint position the policy expects at the *end* of the policy step,
so within a step, while q moves from q[t-1] to q[t], the substeps see on average

    e_mid = q_ref[t] - (q[t-1] + q[t]) / 2  =  (q_ref[t] - q[t])  +  (q[t] - q[t-1]) / 2
                                               prediction error      half the step's own motion

This rolls the shipped policy out undisturbed (PD, Original) at command (0.5, 0, 0) and, per joint
over stance samples (the foot in contact at both ends of the step, the first 1 s left out),
reports the means of e_mid, of the prediction error and of the half step, and the correlation of
e_mid with the half step. A mean e_mid of the stance sweep's sign is a bias the integral law
integrates into torque along the sweep.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import constants as c
from envs.a1 import disturbance as D
from eval import mechanism, policies
from rl2ac_jax import controller as ctrl_lib


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    num_robots: int = 8
    seconds: float = 4.0
    seed: int = 0
    out: str = "benchmarks/out/qref_lead.json"


def lead_stats(q, q_ref, contact, t0: int) -> list[dict]:
    """Per joint over stance samples: q, q_ref [T, B, 12], contact [T, B, 4] (numpy), samples t >= t0."""
    e_mid = q_ref[1:] - 0.5 * (q[:-1] + q[1:])
    pred = q_ref[1:] - q[1:]
    half = 0.5 * (q[1:] - q[:-1])
    stance = np.repeat((contact[1:] > 0) & (contact[:-1] > 0), 3, axis=-1)  # [T-1, B, 12]
    stance[: max(t0 - 1, 0)] = False
    out = []
    for j, name in enumerate(c.JOINT_NAMES):
        m = stance[..., j]
        e, p, h = e_mid[..., j][m], pred[..., j][m], half[..., j][m]
        corr = float(np.corrcoef(e, h)[0, 1]) if e.size > 2 and e.std() > 0 and h.std() > 0 else None
        out.append(dict(joint=name, samples=int(m.sum()), mean_e_mid=float(e.mean()), mean_pred_error=float(p.mean()),
                        mean_half_step=float(h.mean()), rms_e_mid=float(np.sqrt((e ** 2).mean())),
                        corr_e_mid_half_step=corr))
    return out


def main(args: Args) -> dict:
    if args.num_robots < 1 or not args.seconds > 1.0:
        raise SystemExit(f"error: --num-robots must be >= 1 and --seconds > 1 (got {args.num_robots}, {args.seconds})")
    policy, label = policies.resolve(args.checkpoint)
    group = mechanism.Group("fwd_0.5", "original", (0.5, 0.0, 0.0), D.none(),
                            dict(ctrl_lib.PAPER_SETTINGS["heavy_load"]), "commands")
    rec, _, dt = mechanism.simulate(policy, [group], args.num_robots, args.seconds, args.seed)
    alive = rec.alive.min(axis=0) > 0  # robots that never fell
    rows = lead_stats(rec.q[:, alive], rec.q_ref[:, alive], rec.contact[:, alive], int(round(1.0 / dt)))
    print("| joint | stance samples | mean e_mid | mean prediction error | mean half step | RMS e_mid | corr(e_mid, half step) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        corr = "—" if r["corr_e_mid_half_step"] is None else f"{r['corr_e_mid_half_step']:.2f}"
        print(f"| {r['joint']} | {r['samples']} | {r['mean_e_mid']:+.4f} | {r['mean_pred_error']:+.4f} | "
              f"{r['mean_half_step']:+.4f} | {r['rms_e_mid']:.4f} | {corr} |")
    payload = {"rows": rows, "robots_kept": int(alive.sum()), "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label, command=[0.5, 0.0, 0.0], dt=dt)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
