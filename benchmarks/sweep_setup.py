"""What a sweep costs before its rollout: building the envs and the batch of N rows.

    python -m benchmarks.sweep_setup --rows 5376 --out benchmarks/out/sweep_setup.json

Env: A1Env for PD, then for RL2AC, on the flat model (a sweep builds one per law), with the reset
template of envs/a1/env.py `_reset_template` (mjx.make_data, nothing compiled); the reference is
mjx.forward of it jitted afresh, as every A1Env did before 2026-12-21.

Batch: the rows are payload_sweep's at 256 robots (41 groups, 10496 rows), the first N of them,
in the RL2AC program. Timed in one run: `build` as it is (disturbance.stack gathers the distinct
Disturbance objects) and, as the reference, the same stack done leaf by leaf over every row
(`jnp.stack` of N operands per leaf, what stack did before 2026-12-21). Both batches are checked
equal leaf for leaf.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
import tyro
from mujoco import mjx

from benchmarks._common import device_info, write_json
from eval import batch as batch_lib
from envs.a1.env import A1Env
from eval import experiments, programs, sweeps


@dataclasses.dataclass(frozen=True)
class Args:
    rows: int = 5376  # one chunk of payload_sweep at 256 robots (eval/sweeps.py chunk_size)
    num_robots: int = 256
    reference: bool = True  # also time the row-by-row stack
    out: str = "benchmarks/out/sweep_setup.json"


def _timed(fn):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    return out, time.perf_counter() - t0


def main(args: Args) -> dict:
    _, rs = sweeps.rows(experiments.REGISTRY["payload_sweep"].conditions(), args.num_robots)
    if not 1 <= args.rows <= len(rs):
        raise SystemExit(f"--rows {args.rows}: must be in 1..{len(rs)} (payload_sweep at {args.num_robots} robots)")
    rows = rs[: args.rows]
    t0 = time.perf_counter()
    env_pd = A1Env(law="pd")
    jax.block_until_ready(env_pd._data0)
    pd_s = time.perf_counter() - t0
    _, rl2ac_s = _timed(lambda: A1Env(law="rl2ac")._data0)
    _, fresh_s = _timed(lambda: jax.jit(lambda m: mjx.forward(m, mjx.make_data(m)))(env_pd.mjx_model))
    env = programs.env(programs.eval_config("rl2ac", "diagonal", "flat"))
    batch_lib.build(env, rows[:8], 0)  # warm the small jitted helpers
    b, build_s = _timed(lambda: batch_lib.build(env, rows, 0))
    res = {"env_init_first_s": round(pd_s, 3), "env_init_next_s": round(rl2ac_s, 3),
           "forward_jitted_afresh_s": round(fresh_s, 3),
           "rows": args.rows, "distinct_disturbances": len({id(r.disturbance) for r in rows}),
           "build_s": round(build_s, 3)}
    if args.reference:
        items = [r.disturbance for r in rows]
        ref, ref_s = _timed(lambda: jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *items))
        same = all(np.array_equal(np.asarray(x), np.asarray(y))
                   for x, y in zip(jax.tree_util.tree_leaves(ref), jax.tree_util.tree_leaves(b.disturbance)))
        if not same:
            raise SystemExit("the gathered stack differs from the row-by-row one")
        res.update(row_by_row_stack_s=round(ref_s, 3), speedup_stack_vs_build=round(ref_s / build_s, 1))
    payload = {"benchmark": "sweep_setup", "args": dataclasses.asdict(args), "device": device_info(), "results": res}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
