"""What XLA's flags cost and buy the trainer's iteration: its first call (trace, compile, one
run) and its steady time, under each set of XLA_FLAGS, each in a fresh process with the
compilation cache off.

    python -m benchmarks.train_compile --num-envs 16384 \
        --variants "" "xla_gpu_autotune_level=0" "xla_gpu_triton_gemm_any=false"

On a GPU the first call is most of the time to walk from scratch (about 60 s of the 191 s at
16384 envs on an H200, docs/performance.md); XLA spends part of it autotuning kernels, which
`xla_gpu_autotune_level` lowers. Each variant's flags are added to the inherited XLA_FLAGS (""
: those alone, the baseline); a flag XLA does not know aborts the probe, reported in one line.
The iteration is `python -m train`'s at its defaults (TrainConfig), fresh state, placed as the
loop places it. Prints a row per variant and writes JSON. Not a test.
"""

from __future__ import annotations

import dataclasses
import os

import tyro

from benchmarks._common import device_info, run_probe, write_json

PROBE = r"""
import json, sys, time
import jax
jax.config.update("jax_enable_compilation_cache", False)
from rl2ac_jax import sharding
from train import loop
from train.config import TrainConfig

num_envs, calls = int(sys.argv[1]), int(sys.argv[2])
trainer = loop.make_trainer(TrainConfig(num_envs=num_envs, output_dir="unused"))
state = sharding.place(loop.fresh_start(trainer).state)
key, k_reset = jax.random.split(state.key)
env_state = jax.block_until_ready(trainer.reset(jax.random.split(k_reset, num_envs)))
state = state.replace(key=key)
t0 = time.perf_counter()
state, env_state, metrics = jax.block_until_ready(trainer.iteration(state, env_state))
first = time.perf_counter() - t0
t0 = time.perf_counter()
for _ in range(calls):
    state, env_state, metrics = jax.block_until_ready(trainer.iteration(state, env_state))
seconds = (time.perf_counter() - t0) / calls
steps = num_envs * trainer.config.ppo.unroll_length
print(json.dumps({"first_call_s": round(first, 2), "iteration_s": round(seconds, 5),
                  "env_steps_per_s": round(steps / seconds), "approx_kl": float(metrics["ppo/approx_kl"])}))
"""


@dataclasses.dataclass(frozen=True)
class Args:
    num_envs: int = 16384  # the trainer's default
    calls: int = 5  # timed iterations after the first
    # XLA_FLAGS sets, each "name=value name=value" (the leading -- is added), beside the inherited ones
    variants: tuple[str, ...] = ("", "xla_gpu_autotune_level=0")
    out: str = "benchmarks/out/train_compile.json"


def compose_flags(inherited: str, variant: str) -> str:
    """The inherited XLA_FLAGS with the variant's on top (a flag named in both: the variant's)."""
    extra = ["--" + f.lstrip("-") for f in variant.split()]
    names = {f.split("=")[0] for f in extra}
    kept = [f for f in inherited.split() if f.split("=")[0] not in names]
    return " ".join(kept + extra)


def main(args: Args) -> dict:
    rows, inherited = [], os.environ.get("XLA_FLAGS", "")
    for variant in args.variants:
        flags = compose_flags(inherited, variant)
        row = {"variant": variant, "xla_flags": flags,
               **run_probe(PROBE, [str(args.num_envs), str(args.calls)], flags, timeout=1800)}
        print(row, flush=True)
        rows.append(row)
    payload = {"benchmark": "train_compile", "args": dataclasses.asdict(args), "device": device_info(), "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
