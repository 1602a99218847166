"""Benchmark: is the DOB's nominal inertia J_n what slows the robot? (MJX; on a 2-core CPU about
7 minutes for two conditions x four variants at 16 robots x 10 s)

    python -m studies.dob_inertia --only nominal,payload_10kg --variants baseline,dob,dob_j0,dob_j4 \
        --out benchmarks/out/dob_inertia.json

The DOB (rl2ac_jax/dob.py) estimates d_hat = Q(s) (J_n s qd - tau_o), with J_n the diagonal of
the joint-space mass matrix at the home pose. On a stance leg the foot is held by the ground, so
the joint's motion is set by the contact, not by J_n; if J_n's model were what makes the
undisturbed DOB walk slower than PD, scaling it would change the speed. Variants, on the same
robots as PD, each the law at the env's cut-off (w_c 30 rad/s until 2026-12-21, now 5; `--cutoff` sets another) with J_n scaled
(dob.Params.inertia_scale):

    baseline      PD (Eq. 2)
    dob           J_n as shipped
    dob_j0        J_n x 0: d_hat = -Q(s) tau_o, the torque residual alone, no acceleration term
    dob_j4        J_n x 4
    dob_jq        J_n x 0.25
    dob_now...    the same four on dob_now (the policy's load referenced to the reference for now)

Per row: v_x [95% CI], fall rate, tracking error, mean stepping frequency (Hz), and robot 0's
mean stance compensation -d_hat per joint (Nm; thigh and calf printed per leg).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from studies.reference_now import TABLE, stance_torque
from eval import policies, sweeps
from rl2ac_jax.controller import PAPER_SETTINGS

SCALES = {"": 1.0, "_j0": 0.0, "_jq": 0.25, "_j4": 4.0}  # J_n multiplier by variant suffix
BASES = ("dob", "dob_now")
VARIANTS = ("baseline",) + tuple(b + s for b in BASES for s in SCALES)


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    num_robots: int = 16
    seconds: float = 10.0
    warmup: float = 1.0
    seed: int = 0
    only: str = "nominal,payload_10kg"  # nominal + experiments.COMPENSATOR_DISTURBANCES
    variants: str = "baseline,dob,dob_j0,dob_j4"
    cutoff: float | None = None  # w_c, rad/s, of every DOB variant (default: the env's)
    out: str = "benchmarks/out/dob_inertia.json"


def main(args: Args) -> dict:
    keep = tuple(s.strip() for s in args.only.split(","))
    variants = tuple(s.strip() for s in args.variants.split(","))
    bad = sorted(set(keep) - set(TABLE)) + sorted(set(variants) - set(VARIANTS))
    bad_cutoff = args.cutoff is not None and not args.cutoff > 0
    if bad or bad_cutoff or args.num_robots < 1 or not args.seconds > args.warmup >= 0:
        raise SystemExit(f"error: need --only within {tuple(TABLE)} and --variants within {VARIANTS} (got {bad}), "
                         f"--num-robots >= 1, --seconds > --warmup >= 0 and --cutoff > 0")
    policy, label = policies.resolve(args.checkpoint)
    conds = []
    for name in keep:
        d, command, paper = TABLE[name]
        for v in variants:
            law = "baseline" if v == "baseline" else "dob_now" if v.startswith("dob_now") else "dob"
            wc = {} if args.cutoff is None else {"cutoff": args.cutoff}
            scale = {} if law == "baseline" else {law: {"inertia_scale": SCALES[v[len(law):]], **wc}}
            conds.append(sweeps.Condition(f"{name}|{v}", d, command=command, settings=dict(PAPER_SETTINGS[paper]),
                                          law_settings=scale, modes=(law,)))
    groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed,
                        warmup=args.warmup, progress=False)
    rows = []
    for g in groups:
        r = sweeps.summary_row(g)
        r["gait_frequency_mean"] = float(np.mean(r["gait_frequency"]))
        r["robot0_stance_tau_comp"] = stance_torque(g, args.seconds, args.warmup)
        rows.append(r)
        legs = np.asarray(r["robot0_stance_tau_comp"]).reshape(4, 3)[:, 1:]  # thigh, calf per leg
        print(f"{r['condition']:24s} v_x {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}]  "
              f"falls {r['fall_rate']:.2f}  track {r['tracking_error']:.3f}  step {r['gait_frequency_mean']:.2f} Hz  "
              "stance tau_comp (thigh, calf) " + " ".join(f"{t:+.2f},{c:+.2f}" for t, c in legs), flush=True)
    payload = {"rows": rows, "scales": {b + s: x for b in BASES for s, x in SCALES.items()}, "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
