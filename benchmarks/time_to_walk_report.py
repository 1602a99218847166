"""The time to walk, read from a `python -m train` run folder (seconds to run).

    python -m benchmarks.time_to_walk_report runs/s --out benchmarks/out/time_to_walk.json

The in-training walk check (`--eval-interval`, train/evaluate.py: nominal robots, deterministic,
at the training physics) logs walk/<condition>/<quantity> every few iterations. This lists, per
check, the env steps, the seconds since training began (compile and evals included) and the
figures, marks the checks that meet the nominal walking criteria (eval.walk.CRITERIA: vx >= 0.45
and falls <= 2% at (0.5, 0, 0), vx within 0.05 of 0.2 at (0.2, 0, 0), yaw rate within 0.1 of 0.5
at (0, 0, 0.5)),
and reports the first one that does. The Table II criterion is not in the in-training check; it
comes from `python -m eval.walk` on a checkpoint.

Seconds since training began: metrics.jsonl's `elapsed_s` where the trainer wrote it; for runs
from before it did, the TensorBoard events' wall-clock time less the run's line in commands.log
(written after the env is built, before the first compile).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import pathlib
import struct

import tyro

from benchmarks._common import write_json
from eval.walk import IN_TRAINING, passes_in_training  # no jax at its top level

CONDITIONS = IN_TRAINING  # the in-training check's conditions
QUANTITIES = ("vx", "vy", "yaw_rate", "fall")


@dataclasses.dataclass(frozen=True)
class Args:
    run_dir: tyro.conf.Positional[str]  # a `python -m train` output folder (one run, not a chain)
    out: str = "benchmarks/out/time_to_walk.json"


def _events(path: pathlib.Path) -> dict[int, dict]:
    """{env_steps: {tag: value, "wall": unix seconds}} from one TensorBoard event file."""
    from tensorboardX.proto import event_pb2  # tensorboardX is a dependency; its proto parses events

    data, i, out = path.read_bytes(), 0, {}
    while i + 12 <= len(data):
        (n,) = struct.unpack("<Q", data[i:i + 8])  # TFRecord: length, its crc, the record, its crc
        event = event_pb2.Event.FromString(data[i + 12:i + 12 + n])
        i += 12 + n + 4
        for v in event.summary.value:
            row = out.setdefault(int(event.step), {"wall": event.wall_time})
            row[v.tag] = v.simple_value
    return out


def _start_time(run_dir: pathlib.Path) -> float:
    lines = (run_dir / "commands.log").read_text().split("\n")
    lines = [line for line in lines if line.strip()]
    if len(lines) != 1:
        raise SystemExit(f"error: {run_dir}/commands.log has {len(lines)} runs; this reads a run started from "
                         "scratch, not a --resume chain")
    return datetime.datetime.fromisoformat(lines[0].split()[0]).timestamp()


def report(run_dir: pathlib.Path) -> dict:
    metrics = run_dir / "metrics.jsonl"
    if not metrics.is_file():
        raise SystemExit(f"error: {metrics} not found; pass a `python -m train` output folder")
    rows = [json.loads(line) for line in metrics.read_text().splitlines() if line.strip()]
    checks = [r for r in rows if all(f"walk/{c}/vx" in r for c in CONDITIONS)]
    if not checks:
        raise SystemExit(f"error: {metrics} has no walk/* rows; train with --eval-interval N")
    if any("elapsed_s" not in r for r in checks):  # a run from before the trainer logged elapsed_s
        files = sorted((run_dir / "tensorboard").glob("events.out.tfevents.*"))
        if len(files) != 1:
            raise SystemExit(f"error: need elapsed_s in {metrics} or one TensorBoard event file (found {len(files)})")
        events, t0 = _events(files[0]), _start_time(run_dir)
        # the last rows of a killed run may lack their (unflushed) events: elapsed_s None
        checks = [dict(r, elapsed_s=round(events[r["env_steps"]]["wall"] - t0, 1) if r["env_steps"] in events
                       else None) for r in checks]
    table = []
    for r in checks:
        walk = {f"{c}/{q}": round(float(r[f"walk/{c}/{q}"]), 4) for c in CONDITIONS for q in QUANTITIES}
        table.append(dict(iteration=r.get("iteration"), env_steps=r["env_steps"], elapsed_s=r["elapsed_s"],
                          walk=walk, passes=passes_in_training(walk)))
    first = next((t for t in table if t["passes"] and t["elapsed_s"] is not None), None)
    return {"benchmark": "time_to_walk_report", "run_dir": str(run_dir), "checks": table, "first_pass": first}


def main(args: Args) -> dict:
    payload = report(pathlib.Path(args.run_dir))
    for t in payload["checks"]:
        w = t["walk"]
        elapsed = "      ?" if t["elapsed_s"] is None else f"{t['elapsed_s']:7.1f}"
        print(f"it {t['iteration']:>5} {t['env_steps'] / 1e6:6.1f}M {elapsed} s  vx@0.5 {w['vx05/vx']:.3f} "
              f"(falls {w['vx05/fall']:.3f})  vx@0.2 {w['vx02/vx']:.3f}  yaw@0.5 {w['yaw05/yaw_rate']:.3f}"
              + ("  PASS" if t["passes"] else ""))
    f = payload["first_pass"]
    print("first pass: none" if f is None else
          f"first pass: iteration {f['iteration']}, {f['env_steps'] / 1e6:.1f}M env steps, {f['elapsed_s']:.1f} s "
          "after training began")
    write_json(args.out, payload, echo=False)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
