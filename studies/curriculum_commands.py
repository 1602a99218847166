"""Benchmark: what legged_gym's terrain curriculum does to a *perfect* tracker, per command mode.

    python -m studies.curriculum_commands --out benchmarks/results/curriculum_commands.json

A robot that tracks its command exactly (body-frame v_xy, yaw rate) is integrated in the plane
over one episode, with the env's command sampling (EnvConfig ranges, resample every 10 s) in
each EnvConfig.commands.mode; the curriculum rule (`envs.a1.terrain.curriculum_level`) is then
applied at the episode's end: up when it left its 8 m tile (more than half a tile from its spawn
point: the env ends the episode there), down when it ended nearer than |cmd_xy| episode_s / 2.
No physics and no policy: this is the ceiling the command sampling puts on the curriculum. Under
yaw-rate commands a perfect tracker walks a circle of radius |v_xy| / |yaw rate| and is demoted
whenever that circle is too small, however well it walks.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import tyro


@dataclasses.dataclass(frozen=True)
class Args:
    num_robots: int = 100_000
    seed: int = 0
    out: str = "benchmarks/out/curriculum_commands.json"


def episode(mode: str, n: int, rng: np.random.Generator) -> dict:
    """Fractions of n perfect trackers promoted / demoted / kept at one episode's end."""
    from envs.a1 import terrain
    from envs.a1.env import HEADING_GAIN, CommandConfig, EnvConfig

    cfg = EnvConfig(commands=CommandConfig(mode=mode))
    dt = cfg.sim.dt * cfg.sim.n_substeps  # the policy step
    lo = np.array([cfg.commands.x[0], cfg.commands.y[0], cfg.commands.yaw[0]])
    hi = np.array([cfg.commands.x[1], cfg.commands.y[1], cfg.commands.yaw[1]])
    steps, half = cfg.episode_length, terrain.TILE_SIZE / 2
    xy, yaw = np.zeros((n, 2)), rng.uniform(-np.pi, np.pi, n)
    left = np.zeros(n, bool)
    for t in range(steps):
        if t % cfg.commands.resample_steps == 0:
            cmd = rng.uniform(lo, hi, (n, 3))
            heading = rng.uniform(-np.pi, np.pi, n)
        if cfg.heading_command:
            err = np.arctan2(np.sin(heading - yaw), np.cos(heading - yaw))
            cmd[:, 2] = np.clip(HEADING_GAIN * err, lo[2], hi[2])
        moving = ~left
        c, s = np.cos(yaw), np.sin(yaw)
        v = np.stack([c * cmd[:, 0] - s * cmd[:, 1], s * cmd[:, 0] + c * cmd[:, 1]], -1)
        xy[moving] += v[moving] * dt
        yaw[moving] += cmd[moving, 2] * dt
        left |= np.any(np.abs(xy) > half, axis=1)
    distance = np.linalg.norm(xy, axis=1)
    up = distance > half
    down = (distance < np.linalg.norm(cmd[:, :2], axis=1) * steps * dt * 0.5) & ~up
    return {"promoted": round(float(up.mean()), 4), "demoted": round(float(down.mean()), 4),
            "kept": round(float((~up & ~down).mean()), 4), "n": n}


def main(args: Args) -> dict:
    from benchmarks._common import write_json

    rng = np.random.default_rng(args.seed)
    results = {mode: episode(mode, args.num_robots, rng) for mode in ("yaw_rate", "heading")}
    for mode, r in results.items():
        print(f"{mode:9s} promoted {r['promoted']:.3f} demoted {r['demoted']:.3f} kept {r['kept']:.3f}")
    from eval.io import host_info

    payload = {"benchmark": "curriculum_commands", "args": dataclasses.asdict(args), "device": host_info(),
               "results": results}
    write_json(args.out, payload, echo=False)
    print(json.dumps(payload, indent=2))
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
