"""Benchmark: where contact makes the rollout gradient unreliable.

    python -m studies.tune_reliability --horizons 5 10 20 --num-robots 2 --out benchmarks/out/tune_reliability.json

For each horizon (policy steps) and truncation window, the loss of eval/tune_loss.py under a 19 kg
payload is differentiated in theta = log(kappa, lambda0, k0, gamma0) by reverse-mode AD and by
central differences at two step sizes. Reported per setting: the AD gradient, both differences,
and whether AD agrees in sign with a difference that two step sizes agree on. A smooth loss has
AD = FD; contact events (a foot touching down one substep earlier) make the loss piecewise smooth
and the two drift apart as the horizon grows.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from eval import tune_loss as T
from eval.policies import resolve


@dataclasses.dataclass(frozen=True)
class Args:
    horizons: tuple[int, ...] = (5, 10, 20)  # policy steps
    window: int = 0  # also differentiate the longest horizon with this truncation window (0: skip)
    num_robots: int = 2
    steps: tuple[float, ...] = (0.1, 0.03)  # finite-difference steps in log-space
    checkpoint: Optional[str] = "untrained"
    gamma0: float = 20.0  # a large Gamma0 and k0, so K_hat moves within the horizon
    k0: float = 50.0
    out: str = "benchmarks/out/tune_reliability.json"


def study(env, policy, horizon: int, window: int, args: Args) -> dict:
    dists = D.stack([D.payload(19.0)] * args.num_robots)
    model, in_axes = D.batch_model(env.mjx_model, dists)
    loss = T.make_loss(env, in_axes, horizon, T.LossConfig(window=window))
    batch = (policy, model, jax.random.split(jax.random.PRNGKey(1), args.num_robots), dists,
             jnp.tile(jnp.array([0.5, 0.0, 0.0]), (args.num_robots, 1)), jnp.ones(args.num_robots))
    theta = T.encode(dict(kappa=1.2, lambda0=3.0, k0=args.k0, gamma0=args.gamma0))
    t0 = time.perf_counter()
    (value, aux), grad = jax.jit(jax.value_and_grad(loss, has_aux=True))(theta, *batch)
    grad = np.asarray(grad)
    grad_s = time.perf_counter() - t0
    fwd = jax.jit(loss)
    fd = {h: [T.finite_difference(fwd, theta, i, h, *batch) for i in range(4)] for h in args.steps}
    a, b = (np.asarray(fd[h]) for h in args.steps)
    robust = (np.sign(a) == np.sign(b)) & (np.abs(b) > 5e-6)
    return {"horizon": horizon, "window": window, "loss": float(value), "fall_rate": float(np.mean(aux["fell"])),
            "grad": grad.tolist(), "fd": {str(h): v for h, v in fd.items()},
            "fd_consistent": robust.tolist(),
            "sign_agrees": (np.sign(grad) == np.sign(b)).tolist(),
            "rel_error": (np.abs(grad - b) / np.maximum(np.abs(b), 1e-12)).tolist(),
            "grad_compile_and_run_s": round(grad_s, 1)}


def main(args: Args) -> dict:
    policy, label = resolve(args.checkpoint)
    env = T.tuning_env()
    rows = [study(env, policy, h, 0, args) for h in args.horizons]
    if args.window:
        rows.append(study(env, policy, max(args.horizons), args.window, args))
    payload = {"benchmark": "tune_reliability", "device": device_info(), "policy": label,
               "num_robots": args.num_robots, "settings": list(T.TUNED), "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
