"""Fingerprints of the env's XLA programs: equal hashes before and after a refactor mean the same
programs, so the same numbers and the same speed on every device.

    python -m benchmarks.program_hash --out benchmarks/out/program_hash.json

For each env (PD and RL2AC on the plane, PD on a 3-level mixed_stairs grid with the curriculum)
it lowers `reset` and one 50 Hz `step` (20 x 1 ms substeps of the law, the actuator and mjx.step)
to StableHLO without source locations and prints the sha1 of the text and its length. Nothing
is compiled or run, so it takes seconds on the CPU. Run it on two checkouts (`git worktree add`)
with the same jax / mujoco-mjx versions: the hashes depend on them.
"""

from __future__ import annotations

import dataclasses
import hashlib

import jax
import jax.numpy as jnp
import tyro

from benchmarks._common import device_info, write_json

ENVS = {
    "pd_flat": {},
    "rl2ac_flat": {"law": "rl2ac", "auto_reset": False},
    "pd_mixed_stairs": {"terrain": "mixed_stairs", "curriculum": True, "terrain_levels": 3},
}


@dataclasses.dataclass(frozen=True)
class Args:
    out: str = "benchmarks/out/program_hash.json"


def fingerprint(text: str) -> dict:
    return {"sha1": hashlib.sha1(text.encode()).hexdigest(), "chars": len(text)}


def main(args: Args) -> dict:
    from envs.a1.env import A1Env

    results = {}
    for name, kwargs in ENVS.items():
        env = A1Env(**kwargs)
        key = jax.random.PRNGKey(0)
        state = jax.eval_shape(env.reset, key)
        results[name] = {
            "reset": fingerprint(jax.jit(env.reset).lower(key).as_text(debug_info=False)),
            "step": fingerprint(jax.jit(env.step).lower(state, jnp.zeros(env.action_size)).as_text(debug_info=False)),
        }
    payload = {"benchmark": "program_hash", "args": dataclasses.asdict(args), "device": device_info(),
               "results": results}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
