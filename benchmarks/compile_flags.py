"""What XLA's CPU compile flags cost the tests: one small sweep's first call (trace and compile)
and second call (the run alone) under each set of XLA_FLAGS, each in a fresh process with the
compilation cache off.

    python -m benchmarks.compile_flags --out benchmarks/out/compile_flags.json
    python -m benchmarks.compile_flags --variants "xla_backend_optimization_level=0" \
        "xla_backend_optimization_level=0 xla_llvm_disable_expensive_passes=true"

The sweep is the tests' kind: 4 robots, RL2AC under a 5 kg payload, 0.1 s (5 policy steps of 20
substeps), the untrained policy. tests/conftest.py picks the level from this.
"""

from __future__ import annotations

import dataclasses

import tyro

from benchmarks._common import device_info, run_probe, write_json

PROBE = r"""
import json, time
import jax
jax.config.update("jax_enable_compilation_cache", False)
from envs.a1 import disturbance as D
from eval import policies, sweeps
policy = policies.untrained_policy(jax.random.PRNGKey(0))
conditions = [sweeps.Condition("payload_5kg", D.payload(5.0), modes=("proposed",))]
times = []
for _ in range(2):
    t0 = time.perf_counter()
    groups = sweeps.run(conditions, policy, num_robots=4, seconds=0.1, warmup=0.02, progress=False)
    times.append(time.perf_counter() - t0)
print(json.dumps({"first_s": times[0], "second_s": times[1], "cpu_s": time.process_time(),
                  "mean_vx": float(sweeps.summary_row(groups[0])["mean_vx"])}))
"""


@dataclasses.dataclass(frozen=True)
class Args:
    levels: tuple[int, ...] = (2, 1, 0)  # --xla_backend_optimization_level values (2: XLA's default)
    # XLA_FLAGS sets, each "name=value name=value" (the leading -- is added), run instead of `levels`
    variants: tuple[str, ...] = ()
    out: str = "benchmarks/out/compile_flags.json"


def main(args: Args) -> dict:
    rows = []
    variants = tuple(" ".join("--" + f.lstrip("-") for f in v.split()) for v in args.variants) or tuple(
        f"--xla_backend_optimization_level={level}" for level in args.levels)
    for flags in variants:
        row = {"xla_flags": flags, **run_probe(PROBE, [], flags, timeout=900, JAX_PLATFORMS="cpu")}
        print(row, flush=True)
        rows.append(row)
    payload = {"benchmark": "compile_flags", "args": dataclasses.asdict(args), "device": device_info(), "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
