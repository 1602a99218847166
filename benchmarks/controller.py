"""Benchmark: the RL2AC controller step alone (Eq. 9-15), jitted, vmapped over robots, 20 substeps.

    python benchmarks/controller.py --num-robots 4096 --out benchmarks/out/controller.json

Times one policy step = a lax.scan of 20 controller substeps for every robot, both variants,
and the PD law of Eq. (2) in the same scan as the floor. Prints and writes JSON.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import tyro

from benchmarks._common import device_info, timeit, write_json
from rl2ac_jax import controller as C


@dataclasses.dataclass(frozen=True)
class Args:
    num_robots: int = 4096
    substeps: int = 20
    num_joints: int = 12
    repeats: int = 10
    out: str = "benchmarks/out/controller.json"


def make_policy_step(params: C.Params, substeps: int, law: str):
    """[B] robots x `substeps` controller substeps; the plant is a trivial integrator."""

    def one_robot(state, a, q_ref, q, qd):
        def body(carry, _):
            state, q, qd, tau_meas = carry
            if law == "pd":
                tau = C.pd_torque(params.kp, params.kd, a, q, qd)
            else:
                state, tau = C.step(params, state, a, q_ref, q, qd, tau_meas, jnp.ones_like(q))
            qd = qd + 1e-3 * tau  # keeps q, qd data-dependent so nothing is hoisted
            q = q + 1e-3 * qd
            return (state, q, qd, tau), None

        (state, q, qd, _), _ = jax.lax.scan(body, (state, q, qd, jnp.zeros_like(q)), None, substeps)
        return state, q, qd

    return jax.jit(jax.vmap(one_robot))


def main(args: Args) -> dict:
    B, n = args.num_robots, args.num_joints
    key = jax.random.PRNGKey(0)
    a, q_ref, q, qd = (0.1 * jax.random.normal(k, (B, n)) for k in jax.random.split(key, 4))
    results = {}
    for name, variant, law in [("pd", "diagonal", "pd"), ("rl2ac_diagonal", "diagonal", "rl2ac"), ("rl2ac_full", "full", "rl2ac")]:
        params = C.Params(variant=variant, tau_limit=33.5)
        state = jax.jit(jax.vmap(lambda _: C.init(params, n)))(jnp.arange(B))
        fn = make_policy_step(params, args.substeps, law)
        compile_s, best, _ = timeit(fn, state, a, q_ref, q, qd, repeats=args.repeats)
        results[name] = {
            "compile_s": round(compile_s, 3),
            "policy_step_ms": round(best * 1e3, 4),
            "robot_substeps_per_s": round(B * args.substeps / best),
        }
    payload = {"benchmark": "controller", "args": dataclasses.asdict(args), "device": device_info(), "results": results}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
