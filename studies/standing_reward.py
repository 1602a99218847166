"""Benchmark: what standing still earns of the tracking reward, by command range.

    python -m studies.standing_reward --out benchmarks/results/training_setup/standing_reward_cpu_2026-12-15.json

Table I's tracking terms are w exp(-|v - cmd|^2 / sigma) (sigma 0.25, w 1.0 linear, 0.5 yaw).
A robot that stands (v = 0, w_z = 0) earns their expectation over the command distribution, which
the env samples uniformly per axis from `EnvConfig.commands.x / _y / _yaw`:

    E[exp(-c^2 / sigma)], c ~ U(lo, hi)  =  sqrt(pi sigma) (erf(hi / sqrt sigma) - erf(lo / sqrt sigma)) / (2 (hi - lo))

The linear term factorises over x and y. Perfect tracking earns w_lin + w_yaw = 1.5 per second;
the share standing earns is how little a policy gains by learning to walk at all, the height of
the step out of the standing optimum. Exact (no simulation), checked against a Monte Carlo
estimate of the same expectation through the env's own reward functions.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from benchmarks._common import write_json
from envs.a1 import rewards
from envs.a1.env import EnvConfig

RANGES = {  # (command_x, command_y, command_yaw)
    "env default (EnvConfig)": (EnvConfig().commands.x, EnvConfig().commands.y, EnvConfig().commands.yaw),
    "legged_gym A1 (+-1 on every axis)": ((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)),
    "forward only, x in [0, 1]": ((0.0, 1.0), (0.0, 0.0), (0.0, 0.0)),
    "the experiments' command (0.5, 0, 0)": ((0.5, 0.5), (0.0, 0.0), (0.0, 0.0)),
}


@dataclasses.dataclass(frozen=True)
class Args:
    samples: int = 200_000  # Monte Carlo check through envs/a1/rewards.py
    seed: int = 0
    out: str = "benchmarks/out/standing_reward.json"


def expected_exp(lo: float, hi: float, sigma: float = rewards.TRACKING_SIGMA) -> float:
    """E[exp(-c^2 / sigma)] for c ~ U(lo, hi) (a point mass when lo == hi)."""
    if hi == lo:
        return math.exp(-lo * lo / sigma)
    s = math.sqrt(sigma)
    return math.sqrt(math.pi) * s * (math.erf(hi / s) - math.erf(lo / s)) / (2.0 * (hi - lo))


def standing(ranges, w_lin: float, w_yaw: float) -> dict:
    (x, y, yaw) = ranges
    lin = w_lin * expected_exp(*x) * expected_exp(*y)
    ang = w_yaw * expected_exp(*yaw)
    return {"lin_per_s": lin, "yaw_per_s": ang, "total_per_s": lin + ang,
            "share_of_perfect": (lin + ang) / (w_lin + w_yaw)}


def monte_carlo(ranges, w_lin: float, w_yaw: float, samples: int, key) -> float:
    lo = jnp.array([r[0] for r in ranges])
    hi = jnp.array([r[1] for r in ranges])
    cmd = jax.random.uniform(key, (samples, 3), minval=lo, maxval=hi)
    lin = jax.vmap(rewards.tracking_lin_vel, (None, 0))(jnp.zeros(2), cmd[:, :2])
    ang = jax.vmap(rewards.tracking_ang_vel, (None, 0))(jnp.float32(0.0), cmd[:, 2])
    return float(jnp.mean(w_lin * lin + w_yaw * ang))


def main(args: Args) -> dict:
    w_lin, w_yaw = rewards.WEIGHTS["tracking_lin_vel"], rewards.WEIGHTS["tracking_ang_vel"]
    rows = []
    for i, (name, ranges) in enumerate(RANGES.items()):
        row = {"ranges": name, "command_x": ranges[0], "command_y": ranges[1], "command_yaw": ranges[2],
               **standing(ranges, w_lin, w_yaw)}
        row["monte_carlo_total_per_s"] = monte_carlo(ranges, w_lin, w_yaw, args.samples,
                                                     jax.random.PRNGKey(args.seed + i))
        if abs(row["monte_carlo_total_per_s"] - row["total_per_s"]) > 0.01:
            raise SystemExit(f"closed form {row['total_per_s']:.4f} and Monte Carlo "
                             f"{row['monte_carlo_total_per_s']:.4f} disagree for {name}")
        rows.append(row)
    from benchmarks._common import device_info

    payload = {"benchmark": "standing_reward", "device": device_info(), "tracking_sigma": rewards.TRACKING_SIGMA,
               "w_lin": w_lin, "w_yaw": w_yaw, "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
