"""Benchmark: which Adam iterate a finished tuning run should have kept.

    python -m benchmarks.tune_selection results_tune/tune_heavy_load/results.json --out benchmarks/out/sel.json

Rescores every iterate of a `python -m eval --experiment tune` run (its curve's settings and the
last, in order: the start first) on the run's own validation robots (the same seed, count and
duration unless overridden), keeping each robot's loss, and applies eval.tune.select_iterate:
the lowest iterate among those whose paired improvement over the start is beyond the robots'
noise, else the start. It prints the unguarded pick (the lowest mean) beside the guarded one,
with every iterate's paired difference to the start and its standard error. A run recorded
before the guard was added (2026-12-22) is read the same way; this says what the guard would
have kept there. On another machine than the run's, the contact sequences differ robot by robot
(the rollouts are chaotic), so the means move within their noise.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Optional

import numpy as np
import tyro

from benchmarks._common import device_info, write_json


@dataclasses.dataclass(frozen=True)
class Args:
    results: tyro.conf.Positional[str]  # a tune run's results.json
    num_robots: Optional[int] = None  # default: the run's validation robots
    seconds: Optional[float] = None  # default: the run's
    checkpoint: Optional[str] = None  # default: the run's policy
    out: str = "benchmarks/out/tune_selection.json"


def load_run(path: str) -> dict:
    p = Path(path)
    if not p.is_file():
        raise SystemExit(f"error: {path} does not exist; pass a tune run's results.json "
                         "(OUT/tune_<disturbance>[...]/results.json)")
    try:
        payload = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise SystemExit(f"error: {path} is not readable JSON ({e}); pass a tune run's results.json") from None
    missing = [k for k in ("disturbance", "condition", "curve", "tuned", "settings", "selection") if k not in payload]
    if missing:
        raise SystemExit(f"error: {path} is not a tune run's results.json with a selection (no {', '.join(missing)})")
    return payload


def main(args: Args) -> dict:
    payload = load_run(args.results)
    from eval import experiments, policies, tune
    from eval import tune_loss as T

    s, sel = payload["settings"], payload["selection"]
    cond = next((c for c in experiments.REGISTRY[payload["disturbance"]].conditions()
                 if c.name == payload["condition"] and "proposed" in c.modes), None)
    if cond is None:
        raise SystemExit(f"error: {payload['disturbance']} has no condition {payload['condition']!r} any more")
    policy, label = policies.resolve_or_exit(args.checkpoint or s["policy"])
    num_robots = args.num_robots or sel["num_robots"]
    seconds = args.seconds or s["seconds"]
    env = T.tuning_env(remat=True, variant=s["variant"])
    num_steps = max(1, int(round(seconds / env.dt)))
    model, in_axes = tune._batch(env, cond, num_robots, sel["seed"])[:2]
    params_loss = T.make_params_loss(env, in_axes, num_steps, T.LossConfig(window=s["window"]))
    iterates = [r["settings"] for r in payload["curve"]] + [payload["tuned"]]
    t0 = time.perf_counter()
    losses, pick, cost, compile_s = tune.validate_iterates(env, params_loss, policy, cond, num_robots, iterates,
                                                           sel["seed"])
    print(f"{payload['condition']}: {len(iterates)} iterates on {num_robots} validation robots (seed {sel['seed']}), "
          f"{seconds:g} s; {cost:.1f} s + {compile_s:.1f} s compile")
    print("iterate | loss here | loss in the run | paired diff to the start (se) | beats the start")
    for i, loss in enumerate(losses):
        run_loss = sel["validation_losses"][i] if i < len(sel["validation_losses"]) else None
        d, se = pick["diff"][i], pick["se"][i]
        print(f"{i:7d} | {loss if loss is None else f'{loss:.4f}'} | "
              f"{run_loss if run_loss is None else f'{run_loss:.4f}'} | "
              f"{'—' if d is None else f'{d:+.4f}'} ({'—' if se is None else f'{se:.4f}'}) | {pick['beats_start'][i]}")
    print(f"unguarded pick: iterate {pick['lowest']}; guarded (z {pick['z']:.2f}): iterate {pick['step']}"
          f"{' (the start)' if pick['step'] == 0 else ''}; the run kept iterate {sel['step']}")
    result = {"benchmark": "tune_selection", "args": dataclasses.asdict(args), "device": device_info(),
              "source": {"results": args.results, "condition": payload["condition"], "device": s.get("device"),
                         "kept": sel["step"], "validation_losses": sel["validation_losses"]},
              "policy": label, "num_robots": num_robots, "seconds": seconds, "validation_seed": sel["seed"],
              "iterates": iterates, "losses": losses, "selection": pick, "cost_s": round(cost, 2),
              "compile_s": round(compile_s, 2), "wall_s": round(time.perf_counter() - t0, 1)}
    write_json(args.out, result, echo=False)
    return result


if __name__ == "__main__":
    main(tyro.cli(Args))
