"""Benchmark: time and memory of one gradient of a disturbed rollout in RL2AC's settings.

    python -m benchmarks.tune_grad --num-robots 256 --seconds 5 --out benchmarks/out/tune_grad.json

The loss of eval/tune_loss.py (policy + CENet at 50 Hz, RL2AC and mjx.step at 1 kHz) under a
19 kg payload, differentiated in theta = log(kappa, lambda0, k0, gamma0), for each memory mode:
"remat" (jax.checkpoint over policy steps and substeps, the default), and "plain" (no
checkpoint; it may not fit). Reports compile time, seconds per gradient and per forward loss,
the device's peak memory (where the backend reports it) and the gradient itself. Prints JSON.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from benchmarks._common import device_info, timeit, write_json
from envs.a1 import disturbance as D
from eval import tune_loss as T
from eval.policies import resolve


@dataclasses.dataclass(frozen=True)
class Args:
    num_robots: int = 256
    seconds: float = 5.0
    modes: tuple[str, ...] = ("remat",)  # and/or "plain"
    window: int = 0  # truncation window in policy steps (0: none)
    checkpoint: Optional[str] = "untrained"  # a policy checkpoint (default: untrained weights)
    repeats: int = 3
    out: str = "benchmarks/out/tune_grad.json"


def _peak_bytes() -> Optional[int]:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")


def main(args: Args) -> dict:
    policy, label = resolve(args.checkpoint)
    rows = []
    for mode in args.modes:
        remat = mode == "remat"
        env = T.tuning_env(remat=remat)
        steps = int(round(args.seconds / env.dt))
        dists = D.stack([D.payload(19.0)] * args.num_robots)
        model, in_axes = D.batch_model(env.mjx_model, dists)
        loss = T.make_loss(env, in_axes, steps, T.LossConfig(window=args.window, remat=remat))
        batch = (policy, model, jax.random.split(jax.random.PRNGKey(0), args.num_robots), dists,
                 jnp.tile(jnp.array([0.5, 0.0, 0.0]), (args.num_robots, 1)), jnp.ones(args.num_robots))
        theta = T.encode(dict(kappa=1.2, lambda0=3.0, k0=20.0, gamma0=1.0))
        fwd_compile, fwd_s, _ = timeit(jax.jit(loss), theta, *batch, repeats=args.repeats)
        before = _peak_bytes()
        try:
            compile_s, grad_s, ((value, aux), grad) = timeit(
                jax.jit(jax.value_and_grad(loss, has_aux=True)), theta, *batch, repeats=args.repeats)
        except Exception as e:  # out of memory for "plain": the point of remat
            rows.append({"mode": mode, "error": str(e).splitlines()[0][:300]})
            continue
        peak = _peak_bytes()
        rows.append({
            "mode": mode, "policy_steps": steps, "substeps": steps * env.config.sim.n_substeps,
            "forward_compile_s": round(fwd_compile, 2), "forward_s": round(fwd_s, 4),
            "grad_compile_s": round(compile_s, 2), "grad_s": round(grad_s, 4),
            "grad_over_forward": round(grad_s / fwd_s, 2),
            "peak_bytes_before_grad": before, "peak_bytes": peak,
            "peak_gib": None if peak is None else round(peak / 2**30, 3),
            "loss": float(value), "grad": [float(g) for g in np.asarray(grad)],
            "grad_finite": bool(np.all(np.isfinite(np.asarray(grad)))),
            "fall_rate": float(np.mean(aux["fell"])),
        })
    payload = {"benchmark": "tune_grad", "device": device_info(), "policy": label,
               "num_robots": args.num_robots, "seconds": args.seconds, "window": args.window, "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
