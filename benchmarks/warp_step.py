"""Benchmark: raw mjx.step of the A1 on MJX's JAX implementation against MuJoCo Warp, same batch.

    python -m benchmarks.warp_step --num-robots 4096 8192 --out benchmarks/out/warp_step.json

MJX runs one model on two implementations (`mjx.put_model(m, impl="jax" | "warp")`); MuJoCo Warp is
vendored in mujoco-mjx and needs only the warp-lang package beside it. For each batch size and
each implementation: the A1 MJCF (envs/a1/a1.xml: knee spheres colliding) with the physics of
`--physics` (legged_gym: 5 ms with 5 Newton and 5 line-search iterations, the trainer's before its
defaults became 4 and 3; sweeps: 1 ms with 3), every
robot from the standing pose with its joints perturbed by up to 0.1 rad (robot i's own draw), a
constant zero ctrl, `--steps` raw mjx.step calls in one jitted lax.scan, vmapped over robots; the
best of `--repeats` timed calls after the compiling one. This is the physics ceiling of
benchmarks/train.py's raw_mjx, not the env (whose contact readers use the JAX layout of
`data._impl.contact`, which the Warp implementation keeps as one pool over all robots).

Reported per size: physics steps/s of each implementation, warp_vs_jax (their ratio, same run, same
device), and the trunk height after the steps in both (the same physics should leave the robots
at about the same height). An implementation that cannot run (warp-lang missing, no device for
it) is recorded with its one-line error and the other still runs. Prints and writes JSON. Not a test.
"""

from __future__ import annotations

import dataclasses
import inspect

import jax
import jax.numpy as jnp
import numpy as np
import tyro
from mujoco import mjx

from benchmarks._common import device_info, timeit, write_json
from envs.a1 import constants
from envs.a1 import model as a1_model

PHYSICS = {"legged_gym": (0.005, 5, 5), "sweeps": (0.001, 3, 5)}  # timestep, iterations, ls_iterations
CONTACTS_PER_ROBOT = 16  # the warp pool's size per robot (naconmax = this x robots); the A1 has 8 pairs


@dataclasses.dataclass(frozen=True)
class Args:
    num_robots: tuple[int, ...] = (4096,)
    steps: int = 100  # raw mjx.step calls per timed call
    repeats: int = 3
    physics: str = "legged_gym"  # legged_gym (5 ms, 5 iterations) or sweeps (1 ms, 3)
    impls: tuple[str, ...] = ("jax", "warp")
    out: str = "benchmarks/out/warp_step.json"


def mj_model(physics: str):
    if physics not in PHYSICS:
        raise ValueError(f"--physics {physics!r}: use one of {', '.join(PHYSICS)}")
    m = a1_model.load_mj_model()
    m.opt.timestep, m.opt.iterations, m.opt.ls_iterations = PHYSICS[physics]
    return m


def start_qpos(m, n: int) -> np.ndarray:
    """[n, nq] standing poses, joints perturbed by up to 0.1 rad (robot i's own draw)."""
    q0 = np.array(m.qpos0, np.float32)
    q0[2] = constants.HOME_HEIGHT  # m: the home keyframe's trunk height, feet on the floor
    q0[7:] = np.asarray(constants.Q_DEFAULT, np.float32)
    rng = np.random.default_rng(0)
    q = np.tile(q0, (n, 1))
    q[:, 7:] += rng.uniform(-0.1, 0.1, (n, q0.size - 7)).astype(np.float32)
    return q


def make_batch(m, impl: str, n: int):
    """(mjx.Model, batched mjx.Data [n]) of `impl`."""
    mx = mjx.put_model(m, impl=impl)
    kwargs = {}
    if impl == "warp" and "naconmax" in inspect.signature(mjx.make_data).parameters:
        kwargs["naconmax"] = CONTACTS_PER_ROBOT * n
    qpos = jnp.asarray(start_qpos(m, n))
    data = jax.vmap(lambda q: mjx.make_data(m, impl=impl, **kwargs).replace(qpos=q))(qpos)
    return mx, data


def bench(m, impl: str, n: int, args: Args) -> dict:
    mx, data = make_batch(m, impl, n)

    def roll(d):
        return jax.lax.fori_loop(0, args.steps, lambda _, d: mjx.step(mx, d), d)

    run = jax.jit(lambda d: jax.vmap(roll)(d).qpos[:, 2])
    compile_s, best, height = timeit(run, data, repeats=args.repeats)
    height = np.asarray(height)
    return {"compile_s": round(compile_s, 2), "seconds": round(best, 5),
            "physics_steps_per_s": round(n * args.steps / best),
            "trunk_height_mean": round(float(height.mean()), 4), "trunk_height_std": round(float(height.std()), 4)}


def main(args: Args) -> dict:
    try:
        m = mj_model(args.physics)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    results = {}
    payload = {"benchmark": "warp_step", "args": dataclasses.asdict(args), "device": device_info(),
               "results": results}
    for n in args.num_robots:  # written after each part: a run cut by its limit keeps what finished
        row = results[str(n)] = {}
        for impl in args.impls:
            try:
                row[impl] = bench(m, impl, n, args)
            except Exception as e:  # noqa: BLE001 - recorded, and the other implementation still runs
                row[impl] = {"error": f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"}
            write_json(args.out, payload, echo=False)
        if all("physics_steps_per_s" in row.get(i, {}) for i in ("jax", "warp")):
            row["warp_vs_jax"] = round(row["warp"]["physics_steps_per_s"] / row["jax"]["physics_steps_per_s"], 4)
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
