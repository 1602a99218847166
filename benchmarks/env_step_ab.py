"""Benchmark: the env step's throughput at an older commit against this tree, interleaved in one run.

    python -m benchmarks.env_step_ab --base a9693d6 --rounds 4 --out benchmarks/out/env_step_ab.json

On a shared CPU the host's load moves one `benchmarks.env_step` run by 10-20%, more than a
refactor should. This puts BASE in a temporary git worktree and runs `benchmarks.env_step` there
and here in turn, ROUNDS times each (before, after, before, after, ...), so that both sides see
the same load. It reports each side's median and best policy-step rate for PD and RL2AC, the
ratios after / before, and raw mjx.step's rate (the same code on both sides: its spread is the
host's), and XLA's cost analysis of both sides' compiled step (flops, transcendentals, bytes
accessed, at `--num-robots`; PD and RL2AC): equal flops mean the same arithmetic, whatever the
host's noise. BASE must have `benchmarks/env_step.py` with `--num-robots`, `--steps`, `--repeats`
and `--feet-only`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import tyro

from benchmarks._common import device_info, write_json

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class Args:
    base: str  # the commit to compare against (anything `git worktree add` takes)
    rounds: int = 4  # runs per side, interleaved
    num_robots: int = 64
    steps: int = 10  # policy steps per timed call
    repeats: int = 5  # timed calls per run; each run keeps its best
    out: str = "benchmarks/out/env_step_ab.json"


def _one(tree: Path, args: Args, out: Path) -> dict:
    """One `benchmarks.env_step` run in `tree`: {pd, rl2ac, raw} rates at args.num_robots."""
    cmd = [sys.executable, "-m", "benchmarks.env_step", "--num-robots", str(args.num_robots),
           "--steps", str(args.steps), "--repeats", str(args.repeats), "--no-feet-only", "--out", str(out)]
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"error: benchmarks.env_step failed in {tree}: {done.stderr.strip().splitlines()[-1]}")
    r = json.loads(out.read_text())["results"][str(args.num_robots)]
    r = r.get("flat", r)
    return dict(pd=r["pd"]["policy_steps_per_s"], rl2ac=r["rl2ac"]["policy_steps_per_s"],
                raw=r["raw_mjx_step"]["physics_steps_per_s"])


# XLA's cost analysis of the vmapped env step, run in each tree (an older A1Env took controller=)
COST = """
import json, sys, jax, jax.numpy as jnp
from envs.a1.env import A1Env
def env(law):
    try:
        return A1Env(law=law)
    except (TypeError, ValueError):  # an older EnvConfig: unknown field 'law'
        return A1Env(controller=law)
out = {}
for law in ("pd", "rl2ac"):
    e = env(law)
    state = jax.vmap(e.reset)(jax.random.split(jax.random.PRNGKey(0), int(sys.argv[1])))
    step = jax.jit(jax.vmap(e.step, in_axes=(0, None)))
    c = step.lower(state, jnp.zeros(e.action_size)).compile().cost_analysis()
    c = c[0] if isinstance(c, list) else c
    out[law] = {k: c[k] for k in ("flops", "transcendentals", "bytes accessed") if k in c}
print("COST", json.dumps(out))
"""


def _cost(tree: Path, args: Args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([sys.executable, "-c", COST, str(args.num_robots)], cwd=tree, env=env,
                          capture_output=True, text=True)
    line = [x for x in done.stdout.splitlines() if x.startswith("COST ")]
    if done.returncode != 0 or not line:
        raise SystemExit(f"error: the cost analysis failed in {tree}: {(done.stderr.strip().splitlines() or ['?'])[-1]}")
    return json.loads(line[0][5:])


def main(args: Args) -> dict:
    if args.rounds < 1:
        raise SystemExit(f"error: --rounds must be at least 1, got {args.rounds}")
    with tempfile.TemporaryDirectory(prefix="env_step_ab_") as tmp:
        base_tree = Path(tmp) / "base"
        added = subprocess.run(["git", "worktree", "add", "--detach", str(base_tree), args.base],
                               cwd=ROOT, capture_output=True, text=True)
        if added.returncode != 0:
            raise SystemExit(f"error: cannot check out --base {args.base}: {added.stderr.strip()}")
        try:
            cost = {"before": _cost(base_tree, args), "after": _cost(ROOT, args)}
            print("cost", cost, flush=True)
            runs = {"before": [], "after": []}
            for k in range(args.rounds):
                for side, tree in (("before", base_tree), ("after", ROOT)):
                    runs[side].append(_one(tree, args, Path(tmp) / f"{side}_{k}.json"))
                    print(side, k, runs[side][-1], flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    summary = {side: {k: dict(median=statistics.median(r[k] for r in rows), best=max(r[k] for r in rows))
                      for k in ("pd", "rl2ac", "raw")} for side, rows in runs.items()}
    ratios = {f"{k}_after_vs_before_{s}": round(summary["after"][k][s] / summary["before"][k][s], 4)
              for k in ("pd", "rl2ac") for s in ("median", "best")}
    payload = dict(benchmark="env_step_ab", base=args.base, after=head.stdout.strip() + " (working tree)",
                   args=dataclasses.asdict(args), device=device_info(), cost=cost, runs=runs,
                   summary=summary, ratios=ratios)
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
