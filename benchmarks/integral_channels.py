"""Benchmark: which part of integral_now slows the robot under a payload? (MJX, CPU, about 8 minutes
for three conditions at the defaults)

    python -m benchmarks.integral_channels --only nominal,payload_10kg,rf_torque_hip_mirrored \
        --variants baseline,held,no_hip,leak_50ms --out benchmarks/out/integral_channels.json

integral_now (rl2ac_jax/integral.py, error "q_ref_now") at Ki 100, tau_i,max 10, on the same
robots as PD, in variants that each change one thing:

    baseline    PD (Eq. 2)
    held        the integral held in swing (swing_leak 0, the law before 2026-12-21)
    no_hip      held, with the hip (abduction) joints left out of the integral (stance 0 there)
    leak_20ms   decaying in swing with a 20 ms time constant (swing_leak 50 /s)
    leak_50ms   ... 50 ms (swing_leak 20 /s, integral_now's default)
    leak_150ms  ... 150 ms

Per row: v_x [95% CI], fall rate, tracking error, mean stepping frequency (Hz) and hip amplitude
(rad). `no_hip` is a law made here for the test (a wrapper of integral.step); the others are
integral_now's own settings.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import batch, experiments, policies, sweeps
from rl2ac_jax import integral, laws
from rl2ac_jax.controller import PAPER_SETTINGS

HIP = jnp.asarray([1.0, 0.0, 0.0] * 4, jnp.float32)  # [12]: FR, FL, RR, RL x (hip, thigh, calf)
LEAKS = {"held": 0.0, "leak_20ms": 50.0, "leak_50ms": 20.0, "leak_150ms": 1.0 / 0.15}  # 1/s
VARIANTS = ("baseline", "no_hip") + tuple(LEAKS)


def _no_hip_step(params, state, action, q_ref, q, qd, tau_measured, stance):
    """integral_now with stance 0 on the hips: no integral there (PD only)."""
    return integral.step(params, state, action, q_ref, q, qd, tau_measured, stance * (1.0 - HIP))


def _register_no_hip() -> None:
    if "integral_now_no_hip" in laws.LAWS:
        return
    laws.LAWS["integral_now_no_hip"] = dataclasses.replace(laws.LAWS["integral_now"], name="integral_now_no_hip",
                                                           step=_no_hip_step)
    laws.NAMES = tuple(laws.LAWS)
    sweeps.MODE_SPECS["integral_now_no_hip"] = sweeps.ModeSpec(law="integral_now_no_hip")
    sweeps.MODES = tuple(sweeps.MODE_SPECS)
    batch.LAW_FIELDS["integral_now_no_hip"] = batch.LAW_FIELDS["integral_now"]


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    num_robots: int = 16
    seconds: float = 10.0
    warmup: float = 1.0
    seed: int = 0
    only: str = "nominal,payload_10kg,rf_torque_hip_mirrored"  # nominal + experiments.COMPENSATOR_DISTURBANCES
    variants: str = ",".join(VARIANTS)
    out: str = "benchmarks/out/integral_channels.json"


def main(args: Args) -> dict:
    table = {"nominal": (D.none(), (0.5, 0.0, 0.0), "heavy_load"), **experiments.COMPENSATOR_DISTURBANCES}
    keep = tuple(s.strip() for s in args.only.split(","))
    variants = tuple(s.strip() for s in args.variants.split(","))
    bad = sorted(set(keep) - set(table)) + sorted(set(variants) - set(VARIANTS))
    if bad or args.num_robots < 1 or not args.seconds > args.warmup >= 0:
        raise SystemExit(f"error: need --only within {tuple(table)} and --variants within {VARIANTS} (got {bad}), "
                         f"--num-robots >= 1 and --seconds > --warmup >= 0")
    _register_no_hip()
    policy, label = policies.resolve(args.checkpoint)
    conds = []
    for name in keep:
        d, command, paper = table[name]
        base = dict(disturbance=d, command=command, settings=dict(PAPER_SETTINGS[paper]))
        for v in variants:
            mode = {"baseline": "baseline", "no_hip": "integral_now_no_hip"}.get(v, "integral_now")
            mu = LEAKS.get(v, 0.0)
            conds.append(sweeps.Condition(f"{name}|{v}", modes=(mode,), law_settings={
                "integral_now": {"swing_leak": mu}, "integral_now_no_hip": {"swing_leak": 0.0}}, **base))
    groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed,
                        warmup=args.warmup, progress=False)
    rows = []
    for g in groups:
        r = sweeps.summary_row(g)
        r["gait_frequency_mean"] = float(np.mean(r["gait_frequency"]))
        r["hip_amplitude_mean"] = float(np.mean(r["joint_amplitude"][0::3]))
        rows.append(r)
        print(f"{r['condition']:34s} v_x {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}]  "
              f"falls {r['fall_rate']:.2f}  track {r['tracking_error']:.3f}  step {r['gait_frequency_mean']:.2f} Hz  "
              f"hip amplitude {r['hip_amplitude_mean']:.2f}", flush=True)
    payload = {"rows": rows, "device": device_info(), "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
