"""Benchmark: sweep throughput: the eval rollout with the policy, PD and RL2AC robots in
one batch, against raw mjx.step of the same batch.

    python -m benchmarks.sweep --num-robots 4096 --out benchmarks/out/sweep.json
    python -m benchmarks.sweep --num-robots 4096 --checkpoint checkpoints/rl2ac_a1

One timed call = `--steps` policy steps of eval/rollout.py's jitted rollout (CENet + actor at
50 Hz, 20 substeps of the controller at 1 kHz, recording every Record field) for N robots, half
with adapt = 0 (Baseline: PD) and half with adapt = 1 (Proposed: RL2AC), each under the 19 kg
payload; then the same robots with all-PD and all-RL2AC batches, and raw mjx.step of the same
batched model. Robot physics steps/s = N x steps x 20 / seconds.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import jax
import jax.numpy as jnp
import tyro
from mujoco import mjx

from benchmarks._common import device_info, write_json
from envs.a1 import disturbance as D
from envs.a1.env import A1Env, VmapEnv
from eval import policies
from eval.rollout import make_rollout


@dataclasses.dataclass(frozen=True)
class Args:
    num_robots: int = 4096
    steps: int = 25
    repeats: int = 3
    checkpoint: Optional[str] = "untrained"  # timing does not depend on the weights
    out: str = "benchmarks/out/sweep.json"


def _best(fn, *a, repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*a))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*a))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best


def main(args: Args) -> dict:
    n, key = args.num_robots, jax.random.PRNGKey(0)
    policy, label = policies.resolve(args.checkpoint)
    env = A1Env(law="rl2ac", auto_reset=False, episode_length=10**9)
    dists = D.stack([D.payload(19.0)] * n)
    model, in_axes = D.batch_model(env.mjx_model, dists)
    reset = jax.jit(lambda k, a: VmapEnv(env, model, in_axes).reset(k, dists, command=(0.5, 0.0, 0.0), adapt=a))
    rollout = make_rollout(env, in_axes, args.steps)
    physics = n * args.steps * env.config.sim.n_substeps
    results = {}
    for name, adapt in (("mixed_pd_rl2ac", jnp.arange(n) % 2), ("pd", jnp.zeros(n)), ("rl2ac", jnp.ones(n))):
        state = reset(jax.random.split(key, n), adapt.astype(jnp.float32))
        compile_s, best = _best(lambda s: rollout(policy, model, s)[1].alive, state, repeats=args.repeats)
        results[name] = dict(compile_s=round(compile_s, 2), robot_physics_steps_per_s=round(physics / best),
                             policy_steps_per_s=round(n * args.steps / best))
    data = reset(jax.random.split(key, n), jnp.zeros(n)).pipeline_state
    raw_one = lambda m, d: jax.lax.scan(lambda d, _: (mjx.step(m, d), None), d, None, args.steps * env.config.sim.n_substeps)[0]  # noqa: E731
    raw = jax.jit(lambda d: jax.vmap(raw_one, in_axes=(in_axes, 0))(model, d).qpos)
    compile_s, best = _best(raw, data, repeats=args.repeats)
    results["raw_mjx_step"] = dict(compile_s=round(compile_s, 2), robot_physics_steps_per_s=round(physics / best))
    for name in ("mixed_pd_rl2ac", "pd", "rl2ac"):
        results[f"{name}_vs_raw"] = round(results[name]["robot_physics_steps_per_s"] / results["raw_mjx_step"]["robot_physics_steps_per_s"], 4)
    payload = {"benchmark": "sweep", "args": dataclasses.asdict(args), "policy": label, "device": device_info(), "results": results}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
