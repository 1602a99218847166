"""Benchmark: which part of integral_now slows the robot under a payload? (MJX; on a 2-core CPU about
7 minutes for three conditions x three variants at 16 robots x 10 s)

    python -m studies.integral_channels --only nominal,payload_10kg,rf_torque_hip_mirrored \
        --variants baseline,held,no_hip,leak_50ms --out benchmarks/out/integral_channels.json

integral_now (rl2ac_jax/integral.py, error "q_ref_now") at Ki 100, tau_i,max 10, on the same
robots as PD, in variants that each change one thing:

    baseline    PD (Eq. 2)
    held        the integral held in swing (swing_leak 0, the law before 2026-12-21)
    no_hip      held, with the hip (abduction) joints left out of the integral (stance 0 there)
    no_thigh    held, the thighs left out
    no_calf     held, the calves (knees) left out
    no_thigh_FR held, one leg's thigh left out (_FR, _FL, _RR, _RL; _front, _hind: two legs)
    thigh_x0.25 held, the thighs' Ki scaled by 0.25 (any joint, any scale >= 0, any legs suffix;
                the clamp |Ki xi| <= tau_i,max stays per joint; _x0 is the no_ variant)
    leak_20ms   decaying in swing with a 20 ms time constant (swing_leak 50 /s)
    leak_50ms   ... 50 ms (swing_leak 20 /s, integral_now's default)
    leak_150ms  ... 150 ms
    A+B         both, e.g. no_thigh+leak_50ms

Per row: v_x [95% CI], fall rate, tracking error, mean stepping frequency (Hz) and hip amplitude
(rad), and robot 0's mean stance compensation per joint (Nm). The no_* variants are laws made
here for the test (wrappers of integral.step); the others are integral_now's own settings.
"""

from __future__ import annotations

import dataclasses
import re

import jax.numpy as jnp
import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from studies.reference_now import TABLE, stance_torque
from eval import batch, policies, sweeps
from rl2ac_jax import integral, laws, pytree_params
from rl2ac_jax.controller import PAPER_SETTINGS

JOINT = {"hip": 0, "thigh": 1, "calf": 2}  # within each leg: FR, FL, RR, RL x (hip, thigh, calf)
LEGS = {"": (0, 1, 2, 3), "_FR": (0,), "_FL": (1,), "_RR": (2,), "_RL": (3,), "_front": (0, 1), "_hind": (2, 3)}
LEAKS = {"held": 0.0, "leak_20ms": 50.0, "leak_50ms": 20.0, "leak_150ms": 1.0 / 0.15}  # 1/s
MASKS = tuple(f"no_{j}{g}" for j in JOINT for g in LEGS)
SCALED = re.compile(r"^(hip|thigh|calf)_x(\d+(?:\.\d+)?)(_FR|_FL|_RR|_RL|_front|_hind)?$")  # e.g. thigh_x0.25_front
VARIANTS = ("baseline",) + MASKS + tuple(LEAKS) + ("{hip,thigh,calf}_x{scale}[legs]",)


def _without(mask: str):
    """integral_now.step with stance 0 on one joint of the named legs: no integral there (PD only)."""
    joint, _, legs = mask[3:].partition("_")
    off = {3 * leg + JOINT[joint] for leg in LEGS["_" + legs if legs else ""]}
    keep = jnp.asarray([0.0 if i in off else 1.0 for i in range(12)], jnp.float32)  # [12]

    def step(params, state, action, q_ref, q, qd, tau_measured, stance):
        return integral.step(params, state, action, q_ref, q, qd, tau_measured, stance * keep)

    return step


def _scaled(variant: str):
    """integral_now.step with Ki scaled on one joint of the named legs (the clamp stays tau_i,max)."""
    joint, scale, legs = SCALED.match(variant).groups()
    on = {3 * leg + JOINT[joint] for leg in LEGS[legs or ""]}
    factor = jnp.asarray([float(scale) if i in on else 1.0 for i in range(12)], jnp.float32)  # [12]

    def step(params, state, action, q_ref, q, qd, tau_measured, stance):
        scaled = pytree_params.replace_unchecked(params, ki=params.ki * factor)
        return integral.step(scaled, state, action, q_ref, q, qd, tau_measured, stance)

    return step


def _structural(part: str) -> bool:
    return part.startswith("no_") or SCALED.match(part) is not None


def _valid(variant: str) -> bool:
    parts = variant.split("+")
    known = all(p in MASKS or p in LEAKS or SCALED.match(p) for p in parts)
    return variant == "baseline" or (known and len(parts) == len(set(parts))
                                     and sum(map(_structural, parts)) <= 1 and sum(p in LEAKS for p in parts) <= 1)


def _register(structural: tuple[str, ...]) -> None:
    for part in structural:
        name = f"integral_now_{part}"
        if name in laws.LAWS:
            continue
        step = _without(part) if part.startswith("no_") else _scaled(part)
        laws.LAWS[name] = dataclasses.replace(laws.LAWS["integral_now"], name=name, step=step)
        sweeps.MODE_SPECS[name] = sweeps.ModeSpec(law=name)
        batch.LAW_FIELDS[name] = batch.LAW_FIELDS["integral_now"]
    laws.NAMES = tuple(laws.LAWS)
    sweeps.MODES = tuple(sweeps.MODE_SPECS)


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    num_robots: int = 16
    seconds: float = 10.0
    warmup: float = 1.0
    seed: int = 0
    only: str = "nominal,payload_10kg,rf_torque_hip_mirrored"  # nominal + experiments.COMPENSATOR_DISTURBANCES
    variants: str = "baseline,no_hip,no_thigh,no_calf,held,leak_20ms,leak_50ms,leak_150ms"
    out: str = "benchmarks/out/integral_channels.json"


def main(args: Args) -> dict:
    keep = tuple(s.strip() for s in args.only.split(","))
    variants = tuple(s.strip() for s in args.variants.split(","))
    bad = sorted(set(keep) - set(TABLE)) + sorted(v for v in variants if not _valid(v))
    if bad or args.num_robots < 1 or not args.seconds > args.warmup >= 0:
        raise SystemExit(f"error: need --only within {tuple(TABLE)} and --variants within {VARIANTS} (got {bad}), "
                         f"--num-robots >= 1 and --seconds > --warmup >= 0")
    _register(tuple(sorted({p for v in variants for p in v.split("+") if _structural(p)})))
    policy, label = policies.resolve(args.checkpoint)
    conds = []
    for name in keep:
        d, command, paper = TABLE[name]
        base = dict(disturbance=d, command=command, settings=dict(PAPER_SETTINGS[paper]))
        for v in variants:
            parts = v.split("+")
            mask = [p for p in parts if _structural(p)]
            mode = "baseline" if v == "baseline" else f"integral_now_{mask[0]}" if mask else "integral_now"
            mu = sum(LEAKS.get(p, 0.0) for p in parts)  # held unless a leak_* part
            law_settings = {mode: {"swing_leak": mu}} if mode != "baseline" else {}
            conds.append(sweeps.Condition(f"{name}|{v}", modes=(mode,), law_settings=law_settings, **base))
    groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed,
                        warmup=args.warmup, progress=False)
    rows = []
    for g in groups:
        r = sweeps.summary_row(g)
        r["gait_frequency_mean"] = float(np.mean(r["gait_frequency"]))
        r["hip_amplitude_mean"] = float(np.mean(r["joint_amplitude"][0::3]))
        r["robot0_stance_tau_comp"] = stance_torque(g, args.seconds, args.warmup)
        rows.append(r)
        legs = np.asarray(r["robot0_stance_tau_comp"]).reshape(4, 3)  # FR, FL, RR, RL x (hip, thigh, calf)
        print(f"{r['condition']:34s} v_x {r['mean_vx']:.3f} [{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}]  "
              f"falls {r['fall_rate']:.2f}  track {r['tracking_error']:.3f}  step {r['gait_frequency_mean']:.2f} Hz  "
              f"hip amplitude {r['hip_amplitude_mean']:.2f}  stance tau_comp "
              + " ".join(",".join(f"{t:+.1f}" for t in leg) for leg in legs), flush=True)
    payload = {"rows": rows, "device": device_info(), "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
