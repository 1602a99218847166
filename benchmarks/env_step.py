"""Benchmark: the A1 env step (20 x 1 ms substeps) with PD and with RL2AC, against raw mjx.step.

    python -m benchmarks.env_step --num-robots 4096 16384 --out benchmarks/out/env_step.json
    python -m benchmarks.env_step --terrain rough --num-robots 4096 16384   # flat and rough, same run

`--solver-iterations 1 5` also times PD with that many Newton iterations per substep
(EnvConfig.sim.solver_iterations; the env's default is 3): "pd_iter1_vs_pd" is the rate ratio.

`--legged-gym-dt 3 10` also times PD at legged_gym's training setting, 5 ms x 4 substeps
(EnvConfig.sim.dt / n_substeps), with 3 and 10 Newton iterations: "pd_5ms_iter10_vs_pd_policy_steps"
is its policy-step rate over the default 1 ms x 20.

`--feet-only` (default on) also times PD with the knee spheres' contacts off, as the env was
before they collided: "pd_vs_feet_only" is their cost, same run, same device.

For each N: a jitted, vmapped policy step of the env (controller -> actuator -> mjx.step, 20
substeps, then observation, reward, termination, auto-reset) with Table II randomization, for
the PD controller (training) and RL2AC (deployment, diagonal), and the ceiling: a jitted
lax.scan of 20 raw mjx.step calls on the same randomized model batch. Each timed call runs
`--steps` policy steps inside one lax.scan, so Python dispatch is not in the figure.

`--terrain` (an EnvConfig.terrain.kind: rough, stairs, slope, mixed, fig22) times that terrain
too, in the same process and on the same device, beside flat ground: results[N] holds one
entry per terrain ("flat" always) and, for a terrain, "<terrain>_vs_flat" (its PD physics rate
over flat's). Robots spawn on random tiles of the grid (all difficulty levels).
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import tyro
from mujoco import mjx

from benchmarks._common import device_info, write_json
from envs.a1.env import A1Env, training_env


@dataclasses.dataclass(frozen=True)
class Args:
    num_robots: tuple[int, ...] = (4096, 16384)
    steps: int = 25  # policy steps per timed call
    repeats: int = 3
    variant: str = "diagonal"
    terrain: str = "flat"  # also time this terrain kind beside flat (envs/a1/terrain.py KINDS)
    feet_only: bool = True  # also time PD with the knee spheres not colliding (the old contacts)
    solver_iterations: tuple[int, ...] = ()  # also time PD with these Newton iterations (EnvConfig)
    legged_gym_dt: tuple[int, ...] = ()  # also time PD at legged_gym's 5 ms x 4 substeps with these Newton iterations
    out: str = "benchmarks/out/env_step.json"


def _time(fn, x, repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(x))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(x))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best


def bench(n: int, args: Args, terrain: str = "flat") -> dict:
    out = {}
    key = jax.random.PRNGKey(0)
    kinds = [("pd", {}), ("rl2ac", {})] + ([("pd_feet_only", dict(knee_collision=False))] if args.feet_only else [])
    kinds += [(f"pd_iter{k}", dict(solver_iterations=k)) for k in args.solver_iterations]
    kinds += [(f"pd_5ms_iter{k}", dict(sim_dt=0.005, n_substeps=4, solver_iterations=k)) for k in args.legged_gym_dt]
    for name, extra in kinds:
        env = A1Env(law=name.split("_")[0], variant=args.variant, terrain=terrain, **extra)
        venv = training_env(env, n, key)
        state = jax.jit(venv.reset)(jax.random.split(key, n))
        action = jnp.zeros((n, env.action_size))

        @jax.jit
        def run(s, venv=venv, action=action):
            return jax.lax.scan(lambda s, _: (venv.step(s, action), None), s, None, args.steps)[0].reward

        compile_s, best = _time(run, state, args.repeats)
        out[name] = dict(compile_s=round(compile_s, 2), policy_steps_per_s=round(n * args.steps / best),
                         physics_steps_per_s=round(n * args.steps * env.config.sim.n_substeps / best))
        del state
    # Ceiling: raw mjx.step on the same randomized batch, constant ctrl.
    env = A1Env(terrain=terrain)
    venv = training_env(env, n, key)
    data = jax.jit(venv.reset)(jax.random.split(key, n)).pipeline_state

    def raw_one(m, d):
        return jax.lax.scan(lambda d, _: (mjx.step(m, d), None), d, None, args.steps * env.config.sim.n_substeps)[0]

    raw = jax.jit(lambda d: jax.vmap(raw_one, in_axes=(venv.in_axes, 0))(venv.model, d).qpos)
    compile_s, best = _time(raw, data, args.repeats)
    out["raw_mjx_step"] = dict(compile_s=round(compile_s, 2), physics_steps_per_s=round(n * args.steps * env.config.sim.n_substeps / best))
    raw_rate = out["raw_mjx_step"]["physics_steps_per_s"]
    out["rl2ac_vs_pd"] = round(out["rl2ac"]["physics_steps_per_s"] / out["pd"]["physics_steps_per_s"], 4)
    out["rl2ac_vs_raw"] = round(out["rl2ac"]["physics_steps_per_s"] / raw_rate, 4)
    out["pd_vs_raw"] = round(out["pd"]["physics_steps_per_s"] / raw_rate, 4)
    if args.feet_only:  # knee spheres' cost: feet + knees over feet only
        out["pd_vs_feet_only"] = round(out["pd"]["physics_steps_per_s"] / out["pd_feet_only"]["physics_steps_per_s"], 4)
    for k in args.legged_gym_dt:  # policy steps per second: 4 physics steps of 5 ms against 20 of 1 ms
        rate = out[f"pd_5ms_iter{k}"]["policy_steps_per_s"]
        out[f"pd_5ms_iter{k}_vs_pd_policy_steps"] = round(rate / out["pd"]["policy_steps_per_s"], 4)
    for k in args.solver_iterations:  # a converged contact solve's cost (studies/solver_convergence.py)
        out[f"pd_iter{k}_vs_pd"] = round(out[f"pd_iter{k}"]["physics_steps_per_s"] / out["pd"]["physics_steps_per_s"], 4)
    return out


def main(args: Args) -> dict:
    terrains = ("flat",) if args.terrain == "flat" else ("flat", args.terrain)
    results = {}
    payload = {"benchmark": "env_step", "args": dataclasses.asdict(args), "device": device_info(), "results": results}
    for n in args.num_robots:
        results[str(n)] = {}
        for t in terrains:  # written after each part: a run cut by its time limit keeps what finished
            results[str(n)][t] = bench(n, args, t)
            write_json(args.out, payload)
        if args.terrain != "flat":
            rate = lambda t: results[str(n)][t]["pd"]["physics_steps_per_s"]  # noqa: E731
            results[str(n)][f"{args.terrain}_vs_flat"] = round(rate(args.terrain) / rate("flat"), 4)
            write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
