"""Benchmark: does the shipped policy walk? The walking figures of the flat-ground policy.

    python -m benchmarks.walk --checkpoint checkpoints/rl2ac_a1 --num-robots 256 --seconds 10

Deterministic policy (actor mean, z = μ_z), PD at 1 kHz (Original mode), flat ground, one
jitted eval/rollout.py program per condition:

- "vx05", "vx02", "yaw05": nominal robots (no Table II), fixed commands (0.5, 0, 0),
  (0.2, 0, 0), (0, 0, 0.5);
- "vx05_randomized": Table II randomization (payload, CoM, friction per robot; Kp / Kd / motor
  strength factors per episode), command (0.5, 0, 0).

Per condition: mean body vx / vy / yaw rate over the time after `--settle-s` while the robot is
up (robots that fall count until they fall), the fall rate (fell at any time), and n. Writes JSON
(`--out`, atomically) and prints it.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1.env import A1Env, VmapEnv, training_env
from eval import rollout as rollout_lib
from rl2ac_jax import policy as policy_lib

CONDITIONS = {
    "vx05": ((0.5, 0.0, 0.0), False),
    "vx02": ((0.2, 0.0, 0.0), False),
    "yaw05": ((0.0, 0.0, 0.5), False),
    "vx05_randomized": ((0.5, 0.0, 0.0), True),
}


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str = str(policy_lib.DEFAULT_CHECKPOINT)
    num_robots: int = 256
    seconds: float = 10.0
    settle_s: float = 1.0  # not averaged: the robot starts standing
    seed: int = 0
    conditions: tuple[str, ...] = tuple(CONDITIONS)
    out: str = "benchmarks/out/walk.json"


def evaluate(policy, args: Args, after_each=None) -> dict:
    """{condition: {vx, vy, yaw_rate, fall_rate, n, command}} for the conditions in args;
    after_each(results so far) runs after every condition (main writes the JSON there, so a run
    cut short keeps the conditions it finished)."""
    env = A1Env(controller="rl2ac", auto_reset=False, episode_length=10**9, randomize_actuator=False)
    env_rand = A1Env(controller="rl2ac", auto_reset=False, episode_length=10**9)
    steps, settle = int(round(args.seconds / env.dt)), int(round(args.settle_s / env.dt))
    n = args.num_robots
    out = {}
    for name in args.conditions:
        if name not in CONDITIONS:
            raise SystemExit(f"error: unknown condition {name!r}; choose from {sorted(CONDITIONS)}")
        command, randomized = CONDITIONS[name]
        key = jax.random.PRNGKey(args.seed)
        e = env_rand if randomized else env
        venv = training_env(e, n, jax.random.fold_in(key, 1)) if randomized else VmapEnv(e)
        state = jax.jit(lambda k: venv.reset(k, command=command, adapt=jnp.zeros(n)))(jax.random.split(key, n))
        run = rollout_lib.make_rollout(e, venv.in_axes, steps)
        t0 = time.perf_counter()
        _, rec = jax.block_until_ready(run(policy, venv.model, state))
        seconds = time.perf_counter() - t0
        alive = np.asarray(rec.alive)  # [T, n]
        use = alive * (np.arange(steps) >= settle)[:, None]
        count = np.maximum(use.sum(0), 1.0)
        mean = lambda x: float(np.mean((np.asarray(x) * use).sum(0) / count))  # noqa: E731
        out[name] = dict(
            command=list(command), randomized=randomized, n=n, seconds=args.seconds,
            vx=round(mean(rec.v_body[..., 0]), 4), vy=round(mean(rec.v_body[..., 1]), 4),
            yaw_rate=round(mean(rec.w_z), 4), fall_rate=round(float(1.0 - alive[-1].mean()), 4),
            wall_s_with_compile=round(seconds, 1))
        print(name, out[name], flush=True)
        if after_each is not None:
            after_each(out)
    return out


def main(args: Args) -> dict:
    policy = policy_lib.load_policy(args.checkpoint)
    payload = {"benchmark": "walk", "args": dataclasses.asdict(args), "device": device_info(), "results": {}}
    partial = lambda results: write_json(args.out, dict(payload, results=results), echo=False)  # noqa: E731
    payload["results"] = evaluate(policy, args, after_each=partial)
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
