"""Benchmark: where the shipped policy stops carrying a payload, and how (MuJoCo C, CPU, seconds).

    python -m studies.payload_probe --payloads 0 5 10 15 19 --seconds 3 --out benchmarks/out/payload_probe.json

One robot per (payload, mode) in native MuJoCo at 1 ms (eval/native_a1.py, the numpy runtime;
the same start for every run), command (0.5, 0, 0), Baseline (PD: adapt 0) and Proposed (RL2AC
with the heavy-load settings of Section VI-A, Eq. 9-15). Per run: policy steps until the first
fall (the env's rules: trunk below fall_height, tilt, trunk contact), the trunk height's minimum
while up and at 0.1 s / 0.3 s, mean vx while up, the largest compensation torque |K̂ᵀφ| and the
most bent knee while up. A quick look at the heavy_load failure mode without JAX; the sweeps
(`python -m eval --experiment payload_sweep`) give the statistics.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from envs.a1 import env as env_lib
from envs.a1 import model as a1_model
from eval.native_a1 import numpy_disturbance, sample_start, simulate
from eval.sim2sim import load_runtime
from rl2ac_jax.controller import PAPER_SETTINGS


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    payloads: tuple[float, ...] = (0.0, 5.0, 10.0, 15.0, 19.0)  # kg on the trunk
    seconds: float = 3.0
    seed: int = 0
    out: str = "benchmarks/out/payload_probe.json"


def main(args: Args) -> dict:
    policy, label = load_runtime(args.checkpoint)
    cfg = env_lib.EnvConfig(law="rl2ac", auto_reset=False)
    start = sample_start(np.random.default_rng([args.seed, 0, 0]), (0.5, 0.0, 0.0), cfg, a1_model.load_mj_model())
    rows = []
    for m in args.payloads:
        for mode, adapt in (("baseline", 0.0), ("proposed", 1.0)):
            rec, _ = simulate(policy, numpy_disturbance(D.payload(m)), start, args.seconds, None, adapt=adapt,
                              settings=PAPER_SETTINGS["heavy_load"], variant="diagonal", obs_noise=None,
                              seed=(args.seed, 0, 1), cfg=cfg)
            z, up = rec["pos"][:, 2], int(rec["alive"].sum())
            k = max(up, 1)
            row = dict(payload_kg=m, mode=mode, steps=len(z), steps_up=up, fell=bool(up < len(z)),
                       time_to_fall_s=round(up * cfg.sim.dt * cfg.sim.n_substeps, 3) if up < len(z) else None,
                       z_min_up=round(float(z[:k].min()), 4), z_at_0_1s=round(float(z[5]), 4),
                       z_at_0_3s=round(float(z[15]), 4), vx_up=round(float(rec["v_body"][:k, 0].mean()), 4),
                       # RL2AC's torque (Eq. 15's K_hat^T phi) and the knees while up
                       tau_comp_max_up_nm=round(float(np.abs(rec["tau_comp"][:k]).max()), 3),
                       knee_q_min_up=round(float(rec["q"][:k, 2::3].min()), 3))
            print(row, flush=True)
            rows.append(row)
    payload = {"benchmark": "payload_probe", "args": dataclasses.asdict(args), "policy": label,
               "fall_height_m": cfg.termination.fall_height, "device": device_info(), "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
