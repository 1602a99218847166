"""Benchmark: why the DOB turns the robot left under the dumbbell on the right (MJX; on a 2-core CPU
about 4 minutes at 8 robots x 10 s and two cut-offs, 6.5 at 32 robots and one)

    python -m studies.dob_yaw --num-robots 8 --seconds 10 --out benchmarks/out/dob_yaw.json

Under the 3 kg dumbbell 0.3 m right of the base (Fig. 15-18) PD drifts right (yaw < 0), as in the
paper, while the DOB at w_c 30 drifted left. Is that the DOB reacting to the dumbbell, or a turn
of its own that the dumbbell only adds to? The same robots, PD, RL2AC at the paper's lateral-torque
setting and the DOB (rl2ac_jax/dob.py) at each `--cutoffs` w_c, with no load, the dumbbell on the
right and the dumbbell mirrored to the left (0, +0.3, 0). If the DOB's turn is its own, then

    yaw(DOB, dumbbell) - yaw(PD, dumbbell)  ~  yaw(DOB, no load) - yaw(PD, no load)

so the script prints, per load and law, the yaw minus PD's on the same robot, averaged over
robots, with the 95% CI of that paired difference ("shifts" in the JSON).

Per row: v_x, yaw drift over the rollout (rad, + = left; mean and 95% CI half-width over robots),
falls, mean roll (the gravity vector's body-y component, - = rolled right), stepping frequency per
leg (FR, FL, RR, RL; Hz) and the mean compensation torque on each hip (Nm, over robots and time).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import policies, sweeps
from rl2ac_jax.controller import PAPER_SETTINGS

LOADS = {"no_load": D.none(),
         "dumbbell_right": D.payload(3.0, (0.0, -0.3, 0.0)),  # the paper's (Fig. 15)
         "dumbbell_left": D.payload(3.0, (0.0, 0.3, 0.0))}    # mirrored
LEGS = ("FR", "FL", "RR", "RL")


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    num_robots: int = 8
    seconds: float = 10.0
    warmup: float = 1.0
    seed: int = 0
    cutoffs: str = "5,30"  # the DOB's w_c, rad/s; the first also runs PD and RL2AC beside it
    out: str = "benchmarks/out/dob_yaw.json"


def _row(g: sweeps.Group, seconds: float, warmup: float, cutoff: float | None) -> dict:
    pr = {k: np.asarray(v) for k, v in g.per_robot.items()}
    w = int(round(warmup / (seconds / g.mean_trace["tau_comp"].shape[0])))
    tau = np.asarray(g.mean_trace["tau_comp"][w:]).mean(0).reshape(4, 3)  # [leg, hip/thigh/calf], Nm
    gravity = np.asarray(g.mean_trace["gravity"][w:]).mean(0)  # [3], body frame
    yaw = pr["yaw_drift"]  # [R], rad
    ci = 1.96 * yaw.std(ddof=1) / np.sqrt(len(yaw)) if len(yaw) > 1 else float("nan")
    return dict(load=g.condition.name.split("|")[0], mode=g.mode, cutoff=cutoff, mean_vx=float(pr["mean_vx"].mean()),
                yaw_drift=yaw.round(4).tolist(), yaw_mean=float(yaw.mean()), yaw_ci95=float(ci),
                falls=int(pr["fell"].sum()), roll_gravity_y=float(gravity[1]),
                gait_frequency=pr["gait_frequency"].mean(0).round(3).tolist(), tau_comp_mean=tau.round(3).tolist())


def paired_shifts(rows: list[dict]) -> list[dict]:
    """Per load and non-PD row: the mean over robots of (its yaw drift - PD's, same robot) and the
    95% CI half-width of that paired difference; mode "dob wc<w_c>" for the DOB rows."""
    pd = {r["load"]: np.asarray(r["yaw_drift"]) for r in rows if r["mode"] == "baseline"}
    out = []
    for r in rows:
        if r["mode"] == "baseline":
            continue
        d = np.asarray(r["yaw_drift"]) - pd[r["load"]]  # [R], rad
        mode = r["mode"] if r["cutoff"] is None else f"dob wc{r['cutoff']:g}"
        out.append(dict(load=r["load"], mode=mode, mean=float(d.mean()),
                        ci95=float(1.96 * d.std(ddof=1) / np.sqrt(len(d)))))
    return out


def main(args: Args) -> dict:
    try:
        cutoffs = tuple(float(s) for s in args.cutoffs.split(","))
    except ValueError:
        cutoffs = ()
    if not cutoffs or min(cutoffs) <= 0 or args.num_robots < 2 or not args.seconds > args.warmup >= 0:
        raise SystemExit(f"error: need --cutoffs as positive rad/s separated by commas (got {args.cutoffs!r}), "
                         f"--num-robots >= 2 and --seconds > --warmup >= 0")
    policy, label = policies.resolve(args.checkpoint)
    settings = dict(PAPER_SETTINGS["lateral_torque"])
    conds, cut_of = [], {}
    for load, d in LOADS.items():
        for i, wc in enumerate(cutoffs):
            name = f"{load}|wc{wc:g}"
            cut_of[name] = wc
            conds.append(sweeps.Condition(name, d, command=(0.5, 0.0, 0.0), settings=settings,
                                          modes=("baseline", "proposed", "dob") if i == 0 else ("dob",),
                                          law_settings={"dob": {"cutoff": wc}}))
    groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed,
                        warmup=args.warmup, progress=False)
    rows = [_row(g, args.seconds, args.warmup, cut_of[g.condition.name] if g.mode == "dob" else None) for g in groups]
    for r in rows:
        label_mode = r["mode"] if r["cutoff"] is None else f"dob wc{r['cutoff']:g}"
        print(f"{r['load']:15s} {label_mode:9s} v_x {r['mean_vx']:.3f}  yaw {r['yaw_mean']:+.3f} ±{r['yaw_ci95']:.3f}  "
              f"falls {r['falls']}  roll g_y {r['roll_gravity_y']:+.3f}  steps "
              + " ".join(f"{leg} {f:.2f}" for leg, f in zip(LEGS, r["gait_frequency"]))
              + "  hips " + " ".join(f"{t[0]:+.2f}" for t in r["tau_comp_mean"]), flush=True)
    shifts = paired_shifts(rows)
    for s in shifts:
        print(f"{s['load']:15s} {s['mode']:9s} yaw minus PD's on the same robots {s['mean']:+.3f} ±{s['ci95']:.3f}",
              flush=True)
    payload = {"rows": rows, "shifts": shifts, "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload, echo=False)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
