"""Training throughput: where one PPO + CENet iteration spends its time, against raw mjx.step.

    python -m benchmarks.train --num-envs 4096 8192 16384 --out benchmarks/out/train.json

For each batch size, at `python -m train`'s defaults (TrainConfig: the legged_gym physics of
5 ms x 4 substeps with Newton 4 / line search 3, Table II randomization, unroll 24, 5 epochs x 16
minibatches, bfloat16 networks; the earlier defaults are the variant `5:5+mb4+f32`) unless
overridden, in one process on one device, each program compiled once and
then timed over `--iterations` calls (mean; the compile is reported apart):

- `iteration`: the jitted iteration as `python -m train` runs it (collect, then update);
- `loop`: the same through train.loop.run, the training loop's own per-iteration host work
  (metrics to the host every iteration);
- `collect`: the rollout alone (behaviour policy + env step: physics, the law, observation and
  history, reward, termination, auto-reset), unroll_length steps of every env;
- `env`: the env's step alone in the same scan, zero actions (no policy);
- `raw_mjx`: raw mjx.step, unroll_length x n_substeps of them in one scan, on the same
  randomized model batch and solver options: the ceiling;
- `update`: iteration - collect (GAE, the SGD epochs, the normaliser update);
- `walk_eval`: one in-training walking check (train/evaluate.py; every --eval-interval
  iterations in training) and `checkpoint`: one full checkpoint write.

`--variants 4:3 mb16 4:3+mb16` also times each size (or those in `--variants-at`) with other
settings beside the defaults, in the same run (iteration, loop and raw_mjx; keyed "N@4:3"):
`ITER:LS` Newton : line-search iterations in the training physics (studies/solver_convergence.py
says which of them still converge at 5 ms), `mbM` M minibatches per epoch (at more envs, the
count that keeps the default's minibatch size keeps its SGD steps per env step), `bf16` / `f32` the
networks computed in bfloat16 / float32 (PPOConfig.network_dtype; the physics stays float32), `unrollK` the
substep scan unrolled K times (SimConfig.scan_unroll), several joined by `+`.

env steps/s = num_envs x unroll_length / seconds; physics steps/s = env steps/s x n_substeps;
`fraction_of_raw` = a program's physics steps/s over raw_mjx's. Prints and writes JSON.
Not a test.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
import tyro
from mujoco import mjx

from benchmarks._common import device_info, write_json
from train import checkpoint, evaluate, loop, rollout
from envs.a1 import config as env_config_lib
from train.config import TRAIN_ENV, EnvKwargValue, PPOConfig, TrainConfig


@dataclasses.dataclass(frozen=True)
class Args:
    num_envs: tuple[int, ...] = (16384,)  # the trainer's default (16 minibatches: 24,576 steps each)
    iterations: int = 5  # timed calls per program, after the compiling one
    unroll_length: int = 24
    num_minibatches: int = PPOConfig.num_minibatches  # the trainer's default
    env_kwargs: dict[str, EnvKwargValue] = dataclasses.field(default_factory=dict)  # as `python -m train --env-kwargs`
    # sizes that also get collect / env / update / shares / walk_eval / checkpoint (raw_mjx and
    # fraction_of_raw are measured at every size); () : the largest (their compiles cost about
    # 90 s a size on one H200, so three sizes with all phases do not fit a 10-minute run)
    phases_at: tuple[int, ...] = ()
    # "ITER:LS", "mbM", "bf16" or "f32", "unrollK", or several joined by "+": also time the sizes with these
    # Newton and line-search iterations, M minibatches, bfloat16 or float32 networks, the substep scan
    # unrolled K times (the phases are timed at the defaults only)
    variants: tuple[str, ...] = ()
    variants_at: tuple[int, ...] = ()  # sizes that get the variants; () : all of them
    seed: int = 0
    out: str = "benchmarks/out/train.json"


def times_phases(num_envs: int, args: Args, variant: Optional["Variant"] = None) -> bool:
    """Whether this size (at the defaults, not a variant) also gets the phases: those in
    --phases-at, or without it the largest of --num-envs."""
    return (variant is None or variant == Variant()) and num_envs in (args.phases_at or (max(args.num_envs),))


def _timed(fn, *args, repeats: int):
    """(compile + first call seconds, mean seconds of `repeats` more calls, last output)."""
    tic = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - tic
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - tic)
    return first, float(np.mean(times)), out


DTYPES = {"bf16": "bfloat16", "f32": "float32"}  # --variants tokens of the networks' compute dtype


@dataclasses.dataclass(frozen=True)
class Variant:
    """Settings timed beside the defaults: Newton : line-search iterations, minibatches, dtype."""
    solver: tuple[int, int] | None = None
    num_minibatches: int | None = None
    network_dtype: str | None = None  # "bfloat16" (bf16) or "float32" (f32); None: the trainer's default
    scan_unroll: int | None = None


def parse_variant(spec: str) -> Variant:
    """'4:3' / 'mb16' / 'bf16' / 'f32' / 'unroll4' / '4:3+mb16+bf16' -> a Variant; a one-line error otherwise."""
    solver, minibatches, dtype, unroll = None, None, None, None
    for part in spec.split("+"):
        try:
            if part in DTYPES and dtype is None:
                dtype, ok = DTYPES[part], True
            elif part.startswith("unroll") and unroll is None:
                unroll = int(part[6:])
                ok = unroll >= 1
            elif part.startswith("mb") and minibatches is None:
                minibatches = int(part[2:])
                ok = minibatches >= 1
            elif ":" in part and solver is None:
                it, _, ls = part.partition(":")
                solver = (int(it), int(ls))
                ok = min(solver) >= 1
            else:
                ok = False
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(f"--variants entry {spec!r}: write ITER:LS (two positive integers, e.g. 4:3), "
                             "mbM (a positive minibatch count, e.g. mb16), bf16 or f32, unrollK (e.g. unroll4), "
                             "or several joined by '+'")
    return Variant(solver, minibatches, dtype, unroll)


def bench_config(num_envs: int, args: Args, variant: Variant = Variant()) -> TrainConfig:
    """The trainer's config of one timed program (validated: a ConfigError if it can't run)."""
    sim = {}
    if variant.solver is not None:
        sim.update(solver_iterations=variant.solver[0], ls_iterations=variant.solver[1])
    if variant.scan_unroll is not None:
        sim.update(scan_unroll=variant.scan_unroll)
    env = env_config_lib.replace(TRAIN_ENV, sim=sim) if sim else TRAIN_ENV
    return TrainConfig(
        num_envs=num_envs, seed=args.seed, env=env, env_kwargs=dict(args.env_kwargs),
        num_timesteps=num_envs * args.unroll_length * (args.iterations + 2),
        ppo=PPOConfig(unroll_length=args.unroll_length,
                      num_minibatches=variant.num_minibatches or args.num_minibatches,
                      network_dtype=variant.network_dtype or PPOConfig.network_dtype),
    )


def bench(num_envs: int, args: Args, variant: Variant = Variant()) -> dict:
    config = bench_config(num_envs, args, variant)
    num_minibatches = config.ppo.num_minibatches
    tic = time.perf_counter()
    trainer = loop.make_trainer(config)
    setup_s = time.perf_counter() - tic
    env_config = trainer.base_env.unwrapped.config
    substeps = int(env_config.sim.n_substeps)
    steps = num_envs * args.unroll_length  # env steps per iteration
    start = loop.fresh_start(trainer)
    env_state = trainer.reset(jax.random.split(jax.random.PRNGKey(args.seed), num_envs))
    out = {"num_envs": num_envs, "env_steps_per_iteration": steps, "n_substeps": substeps,
           "sim_dt": float(env_config.sim.dt), "solver_iterations": int(env_config.sim.solver_iterations),
           "ls_iterations": int(env_config.sim.ls_iterations), "scan_unroll": int(env_config.sim.scan_unroll),
           "num_minibatches": num_minibatches,
           "network_dtype": config.ppo.network_dtype,
           "setup_s": round(setup_s, 2)}

    def rates(name: str, seconds: float, first: float) -> None:
        out[name] = {"seconds": round(seconds, 5), "first_call_s": round(first, 2),
                     "env_steps_per_s": round(steps / seconds),
                     "physics_steps_per_s": round(steps * substeps / seconds)}

    # The iteration as training runs it (its buffers are donated: thread the state through).
    carry = [start.state, env_state]

    def iterate():
        carry[0], carry[1], metrics = trainer.iteration(carry[0], carry[1])
        return metrics

    first, mean, _ = _timed(iterate, repeats=args.iterations)
    rates("iteration", mean, first)

    # The training loop's own per-iteration work on top (metrics to the host each iteration).
    run = loop.run(trainer, loop.Start(state=loop.host_copy(carry[0])))
    next(run)  # its reset and a first iteration, untimed
    seconds = [next(run).seconds for _ in range(args.iterations)]
    rates("loop", float(np.mean(seconds)), 0.0)
    run.close()

    state, env_state, ppo = carry[0], carry[1], config.ppo
    phases = times_phases(num_envs, args, variant)
    if phases:
        def collect(state, env_state):
            policy = rollout.make_behaviour_policy(trainer.networks, state.params, state.normalizer, ppo)
            env_state, data = rollout.collect(trainer.env, env_state, policy, state.key, ppo.unroll_length)
            return env_state, data.reward

        first, mean, _ = _timed(jax.jit(collect), state, env_state, repeats=args.iterations)
        rates("collect", mean, first)
        out["update"] = {"seconds": round(out["iteration"]["seconds"] - mean, 5)}

        action = jnp.zeros((num_envs, trainer.action_size))

        def env_only(env_state):
            body = lambda s, _: (trainer.env.step(s, action), None)  # noqa: E731
            return jax.lax.scan(body, env_state, None, ppo.unroll_length)[0].reward

        first, mean, _ = _timed(jax.jit(env_only), env_state, repeats=args.iterations)
        rates("env", mean, first)

        walker = evaluate.make_walk_evaluator(trainer)
        if walker is not None:
            tic = time.perf_counter()
            evaluate.walk(walker, state, jax.random.PRNGKey(0))
            first = time.perf_counter() - tic
            tic = time.perf_counter()
            evaluate.walk(walker, state, jax.random.PRNGKey(1))
            out["walk_eval"] = {"seconds": round(time.perf_counter() - tic, 3), "first_call_s": round(first, 2)}
        with tempfile.TemporaryDirectory() as tmp:
            meta = checkpoint.make_meta(trainer, 1, steps, 0.0)
            tic = time.perf_counter()
            checkpoint.save(tmp, 1, state, meta, keep=1)
            out["checkpoint"] = {"seconds": round(time.perf_counter() - tic, 3)}
    # The ceiling: raw mjx.step on the same randomized model batch (the env's own model and
    # in_axes from its training_env) and solver options, constant ctrl.
    venv = trainer.env.env  # EpisodeStatsWrapper -> the env's training_env
    data = env_state.pipeline_state

    def raw_one(m, d):
        body = lambda d, _: (mjx.step(m, d), None)  # noqa: E731
        return jax.lax.scan(body, d, None, ppo.unroll_length * substeps)[0]

    raw = jax.jit(lambda d: jax.vmap(raw_one, in_axes=(venv.in_axes, 0))(venv.model, d).qpos)
    first, mean, _ = _timed(raw, data, repeats=args.iterations)
    rates("raw_mjx", mean, first)
    raw_rate = out["raw_mjx"]["physics_steps_per_s"]
    for name in ("iteration", "loop", "collect", "env"):
        if name in out:
            out[name]["fraction_of_raw"] = round(out[name]["physics_steps_per_s"] / raw_rate, 4)
    if phases:
        total = out["iteration"]["seconds"]
        out["shares"] = {  # of one iteration
            "physics (raw mjx.step)": round(out["raw_mjx"]["seconds"] / total, 4),
            "env beyond physics (law, observation, reward, resets)":
                round((out["env"]["seconds"] - out["raw_mjx"]["seconds"]) / total, 4),
            "behaviour policy in the rollout": round((out["collect"]["seconds"] - out["env"]["seconds"]) / total, 4),
            "update (GAE, SGD, normaliser)": round(out["update"]["seconds"] / total, 4),
        }

    return out


def main(args: Args) -> dict:
    results = {}
    payload = {"benchmark": "train", "args": dataclasses.asdict(args), "device": device_info(),
               "results": results}
    try:  # checked before anything compiles
        variants = {spec: parse_variant(spec) for spec in args.variants}
        stray = sorted(set(args.variants_at) - set(args.num_envs))
        if stray:
            raise ValueError(f"--variants-at {' '.join(map(str, stray))}: not among --num-envs "
                             f"({' '.join(map(str, args.num_envs))})")
        with_variants = [n for n in args.num_envs if not args.variants_at or n in args.variants_at]
        for n in args.num_envs:
            bench_config(n, args)
        for n in with_variants:
            for spec, v in variants.items():
                try:
                    bench_config(n, args, v)
                except ValueError as e:
                    raise ValueError(f"--variants {spec} at {n} envs: {e}") from None
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    for n in args.num_envs:  # written after each size: a run cut by its limit keeps what finished
        results[str(n)] = bench(n, args)
        write_json(args.out, payload)
        if n not in with_variants:
            continue
        for spec, v in variants.items():
            r = results[f"{n}@{spec}"] = bench(n, args, v)
            r["iteration_vs_default"] = round(results[str(n)]["iteration"]["seconds"] / r["iteration"]["seconds"], 4)
            write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
