"""Training throughput: N PPO + CENet iterations of the real env on whatever device there is.

    python benchmarks/train.py --num-envs 4096 --iterations 5 --output benchmarks/results/train.json

Prints and writes JSON: policy steps/s and physics steps/s (x substeps per policy step),
compile time of the jitted iteration, wall time, and the split between collecting and
updating (the collect-only function is compiled and timed separately). Not a test.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import platform
import sys
import time

import jax
import numpy as np
import tyro

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from train import loop, rollout  # noqa: E402
from train.config import PPOConfig, TrainConfig  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Benchmark:
    env_name: str = "rl2ac_a1"
    num_envs: int = 4096
    unroll_length: int = 24
    iterations: int = 5  # timed iterations, after the compiling one
    substeps: int = 20  # physics steps per policy step (1 kHz / 50 Hz)
    measure_collect: bool = True  # also time the collect-only part
    seed: int = 0
    output: str = "benchmarks/results/train.json"


def _timed(fn, *args):
    tic = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - tic


def run(bench: Benchmark) -> dict:
    config = TrainConfig(
        env_name=bench.env_name,
        num_envs=bench.num_envs,
        num_timesteps=bench.num_envs * bench.unroll_length * (bench.iterations + 1),
        seed=bench.seed,
        ppo=PPOConfig(unroll_length=bench.unroll_length),
    )
    wall = time.perf_counter()
    trainer, setup_s = _timed(loop.make_trainer, config)
    start, init_s = _timed(loop.fresh_start, trainer)
    key = jax.random.PRNGKey(bench.seed)
    env_state, reset_s = _timed(trainer.reset, jax.random.split(key, bench.num_envs))

    tic = time.perf_counter()
    compiled = trainer.iteration.lower(start.state, env_state).compile()
    compile_s = time.perf_counter() - tic

    state = start.state
    (state, env_state, _), first_s = _timed(compiled, state, env_state)
    times = []
    for _ in range(bench.iterations):
        (state, env_state, metrics), seconds = _timed(compiled, state, env_state)
        times.append(seconds)
    result = {
        "device": f"{jax.device_count()} x {jax.devices()[0].device_kind}",
        "platform": jax.devices()[0].platform,
        "jax": jax.__version__,
        "python": platform.python_version(),
        "env": bench.env_name,
        "num_envs": bench.num_envs,
        "unroll_length": bench.unroll_length,
        "iterations": bench.iterations,
        "substeps": bench.substeps,
        "setup_s": setup_s,
        "init_s": init_s,
        "reset_s": reset_s,
        "compile_s": compile_s,
        "first_iteration_s": first_s,
        "iteration_s_mean": float(np.mean(times)),
        "iteration_s_min": float(np.min(times)),
    }
    policy_steps = bench.num_envs * bench.unroll_length
    result["policy_steps_per_s"] = policy_steps / result["iteration_s_mean"]
    result["physics_steps_per_s"] = result["policy_steps_per_s"] * bench.substeps

    if bench.measure_collect:
        ppo = config.ppo

        def collect(state, env_state):
            policy = rollout.make_behaviour_policy(
                trainer.networks, state.params, state.normalizer, ppo
            )
            env_state, data = rollout.collect(
                trainer.env, env_state, policy, state.key, ppo.unroll_length
            )
            return env_state, data.reward

        tic = time.perf_counter()
        collect_c = jax.jit(collect).lower(state, env_state).compile()
        result["collect_compile_s"] = time.perf_counter() - tic
        collect_times = []
        for _ in range(bench.iterations):
            (env_state, _), seconds = _timed(collect_c, state, env_state)
            collect_times.append(seconds)
        result["collect_s_mean"] = float(np.mean(collect_times))
        result["update_s_mean_estimate"] = result["iteration_s_mean"] - result["collect_s_mean"]
        result["collect_policy_steps_per_s"] = policy_steps / result["collect_s_mean"]
        result["collect_physics_steps_per_s"] = (
            result["collect_policy_steps_per_s"] * bench.substeps
        )
    result["final_step_reward"] = float(metrics["step/reward"])
    result["wall_s"] = time.perf_counter() - wall
    return result


def main() -> None:
    bench = tyro.cli(Benchmark)
    result = run(bench)
    text = json.dumps(result, indent=2)
    print(text)
    output = pathlib.Path(bench.output)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(text + "\n")


if __name__ == "__main__":
    main()
