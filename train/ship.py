"""Ship a trained policy: `python -m train.ship RUN_DIR [--out checkpoints/rl2ac_a1]`.

Train and ship in one step, from a `python -m train` output folder (a chain of
`--resume` runs included):

- the policy part of the newest checkpoint (CENet, actor, normaliser statistics, JSON; no
  critic, no Adam state: train.checkpoint.export_policy) under OUT/checkpoints/<iteration>/,
  which `rl2ac_jax.policy.load_policy(OUT)` and every `--checkpoint` flag read;
- OUT/config.json (the run's TrainConfig and EnvConfig) and OUT/learning_curve.png (train.curves:
  episode reward, vx at the 0.5 m/s command, fall rate, CENet KL and v̂'s R² vs env steps);
- OUT/policy.json: the commands of the chain (commands.log), iterations, env steps, training
  wall time, card, seed, and the policy's own walking figures (eval/walk.py: nominal
  robots at (0.5, 0, 0), (0.2, 0, 0), (0, 0, 0.5), and Table II-randomized at (0.5, 0, 0)) with
  the walking criteria (eval.walk.CRITERIA) checked one by one.

The walking figures come from `--walk-json`, one or more eval.walk outputs of the policy at one
robot count, duration and seed (e.g. the nominal commands measured on the GPU and the randomized
one on the CPU), merged, or, without it, from running eval.walk here with `--num-robots` / `--seconds`. A rough-terrain
policy (`--out checkpoints/rl2ac_a1_rough`) adds `--terrain-json`, one or more
eval.terrain_walk outputs of the same checkpoint (on the CPU the stairs, the rough tile and
flat ground are run apart); their figures and checks, merged, go into policy.json too, with the
terrain checks (eval.walk.TERRAIN_CHECKS) that none of them ran listed as missing. OUT is written
beside itself and renamed into place when complete; an existing OUT is replaced only with
`--force`.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import shutil
import sys
import tyro

from rl2ac_jax import checkpoint_io
from rl2ac_jax.checkpoint_io import CheckpointError
from rl2ac_jax.policy import DEFAULT_CHECKPOINT
from eval.walk import CRITERIA, TERRAIN_CHECKS, check_criteria  # noqa: F401  (ship.CRITERIA)
from train.config import COMMANDS_FILE, TRAIN_PHYSICS


@dataclasses.dataclass(frozen=True)
class Args:
    run_dir: tyro.conf.Positional[str]  # a `python -m train` output folder
    out: str = str(DEFAULT_CHECKPOINT)
    # eval.walk JSONs of this run's policy, one per condition or several in one (e.g. the nominal
    # commands from a GPU run and the randomized one from a CPU run): merged; none: measure here
    walk_json: tuple[str, ...] = ()
    # eval.terrain_walk JSONs of this run's policy (rough-terrain policies), one
    # per condition or several in one: merged into policy.json as "terrain_walk" / "terrain_checks"
    terrain_json: tuple[str, ...] = ()
    num_robots: int = 256  # for the walk eval when measured here
    seconds: float = 10.0
    force: bool = False  # replace an existing OUT


def read_commands(run_dir: pathlib.Path) -> list[str]:
    path = run_dir / COMMANDS_FILE
    return [line.strip() for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def read_walk(path: str | pathlib.Path, benchmark: str = "walk", flag: str = "--walk-json") -> dict:
    """An eval.<benchmark> JSON with non-empty `results`; a one-line error if it is not one."""
    try:
        payload = json.loads(pathlib.Path(path).read_text())
        results = payload["results"]
        if not isinstance(results, dict) or not results:
            raise ValueError("empty results")
        if payload.get("benchmark", benchmark) != benchmark:
            raise ValueError(f"it is a {payload['benchmark']} output")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"error: {flag} {path} is not an eval.{benchmark} output ({e})") from None
    return payload


def merge(paths: tuple[str, ...] | list[str] | str, benchmark: str, flag: str, same: tuple[str, ...]) -> dict:
    """eval.<benchmark> outputs of one policy and one setting, merged: {"benchmark", "merged_from",
    "args": [each], "device", "devices", "physics", "results", "checks"}; a one-line error when
    their `same` args disagree or a condition appears twice. One path: that output as it is."""
    paths = (paths,) if isinstance(paths, (str, pathlib.Path)) else tuple(paths)
    payloads = [read_walk(p, benchmark, flag) for p in paths]
    if len(payloads) == 1:
        return payloads[0]
    first = payloads[0]
    results, checks = {}, {}
    for path, payload in zip(paths, payloads):
        for key in same:
            mine, theirs = (payload.get("args") or {}).get(key), (first.get("args") or {}).get(key)
            if mine != theirs:
                raise SystemExit(f"error: {flag} {path} has {key} {mine!r}, {paths[0]} has "
                                 f"{theirs!r}; pass outputs of one checkpoint and one setting")
        twice = sorted(set(results) & set(payload["results"]))
        if twice:
            raise SystemExit(f"error: {flag} {path} repeats {', '.join(twice)}; pass each "
                             "condition once")
        results.update(payload["results"])
        checks.update(payload.get("checks", {}))
    return {"benchmark": benchmark, "merged_from": [str(p) for p in paths],
            "args": [p.get("args") for p in payloads], "device": first.get("device"),
            "devices": [p.get("device") for p in payloads],
            "physics": first.get("physics"), "results": results, "checks": checks}


def read_terrain(paths: tuple[str, ...] | list[str]) -> dict:
    """eval.terrain_walk outputs of one checkpoint under one physics and command, merged (`merge`)."""
    return merge(paths, "terrain_walk", "--terrain-json", ("checkpoint", "command", "physics", "num_robots", "level"))


# the walk figures may come from several machines, each with its own path to the one policy:
# what must agree is the measurement, not the folder name
WALK_SAME = ("num_robots", "seconds", "settle_s", "seed")


def read_walks(paths: tuple[str, ...] | list[str] | str) -> dict:
    """eval.walk outputs of one policy at one robot count, duration and seed, merged (`merge`)."""
    return merge(paths, "walk", "--walk-json", WALK_SAME)


def missing_terrain_checks(results: dict) -> list[str]:
    """The terrain checks' conditions (eval.walk.TERRAIN_CHECKS) that the terrain outputs did not run."""
    return [cond for cond, *_ in TERRAIN_CHECKS if cond not in results]


def measure_walk(policy_dir: pathlib.Path, shipped_as: pathlib.Path, num_robots: int, seconds: float) -> dict:
    from eval import walk  # jax and the env: imported only when measured here
    from eval.io import device_info
    from rl2ac_jax import policy as policy_lib

    args = walk.Args(checkpoint=str(policy_dir), num_robots=num_robots, seconds=seconds)
    policy = policy_lib.load_policy(policy_dir)
    results = walk.evaluate(policy, args)
    args = dataclasses.replace(args, checkpoint=str(shipped_as))  # the folder it is renamed to
    return {"benchmark": "walk", "args": dataclasses.asdict(args), "device": device_info(), "results": results}


def describe(config: dict) -> str:
    """What was trained, from the run's TrainConfig record."""
    recorded = config.get("env_config") or {}
    env_group = config.get("env") if isinstance(config.get("env"), dict) else {}
    if "sim" in recorded:  # the env's EnvConfig, with its groups
        sim = recorded["sim"]
        dt, n, iterations = float(sim["dt"]), int(sim["n_substeps"]), sim["solver_iterations"]
        terrain = recorded.get("terrain", {}).get("kind", "flat")
    elif "sim" in env_group:  # a TrainConfig record (a checkpoint's meta): its env group (--env.sim.*)
        flat = config.get("env_kwargs") or {}
        sim = {} if config.get("physics") == "env" else env_group["sim"]  # "env": the env's own 1 ms x 20
        dt, n = float(flat.get("sim_dt", sim.get("dt", 0.001))), int(flat.get("n_substeps", sim.get("n_substeps", 20)))
        iterations = flat.get("solver_iterations", sim.get("solver_iterations", "default"))
        terrain = config.get("terrain", "flat")
        terrain = env_group.get("terrain", {}).get("kind", "flat") if terrain == "flat" else terrain
    else:  # runs from before the groups: the physics preset (before it: "env"), then env_kwargs
        env = {**TRAIN_PHYSICS.get(config.get("physics", "env"), {}), **(config.get("env_kwargs") or {})}
        dt, n, iterations = float(env.get("sim_dt", 0.001)), int(env.get("n_substeps", 20)), env.get(
            "solver_iterations", "default")
        terrain = config.get("terrain", "flat")
    return (f"RL2AC policy (CENet + actor), PPO on {config.get('env_name', 'rl2ac_a1')}, "
            f"terrain {terrain}, PD at {1 / dt:g} Hz ({n} x {dt * 1e3:g} ms physics "
            f"steps per policy step, {iterations} Newton iterations)"
            + (f", warm-started from {config['init_from']}" if config.get("init_from") else "")
            + "; the walk figures are measured at the sweeps' 1 ms x 20")


def ship(args: Args) -> pathlib.Path:
    """Writes OUT (see the module docstring); an error leaves OUT as it was and no temp folder."""
    tmp = pathlib.Path(args.out).expanduser().absolute()
    tmp = tmp.with_name(tmp.name + ".tmp-ship")
    try:
        return _ship(args, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _ship(args: Args, tmp: pathlib.Path) -> pathlib.Path:
    from train import checkpoint, curves  # jax/orbax: after the argument checks

    run_dir = pathlib.Path(args.run_dir).expanduser().absolute()
    out = pathlib.Path(args.out).expanduser().absolute()
    step_dir = checkpoint_io.find_checkpoint(run_dir)
    meta = checkpoint_io.read_meta(step_dir)
    if out.exists() and not args.force:
        raise SystemExit(f"error: {out} exists; pass --force to replace it")
    walk_payload = read_walks(args.walk_json) if args.walk_json else None
    terrain_payload = read_terrain(args.terrain_json) if args.terrain_json else None

    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    checkpoint.export_policy(step_dir, tmp / checkpoint_io.CHECKPOINTS_SUBDIR / step_dir.name)
    if (run_dir / "config.json").is_file():
        shutil.copy(run_dir / "config.json", tmp / "config.json")
    try:
        curves.plot(curves.read_rows(run_dir), tmp / "learning_curve.png", title=f"{run_dir.name}")
    except (OSError, ValueError) as e:  # no metrics.jsonl, or a truncated line of a killed run
        print(f"warning: no learning curve: {str(e).splitlines()[0]}", file=sys.stderr)
    if walk_payload is None:
        walk_payload = measure_walk(tmp, out, args.num_robots, args.seconds)
    criteria = check_criteria(walk_payload["results"])
    missing = [name for name, *_ in CRITERIA if name not in criteria]
    record = {
        "what": describe(meta.get("config") or {}),
        "commands": read_commands(run_dir),
        "iteration": meta.get("iteration"),
        "env_steps": meta.get("env_steps"),
        "wall_time_s": meta.get("wall_time_s"),
        "card": meta.get("device"),
        "jax_version": meta.get("jax_version"),
        "seed": meta.get("seed"),
        "saved_at": meta.get("saved_at"),
        "walk": walk_payload,
        "criteria": criteria,
        "criteria_missing": missing,
        "walks": not missing and all(c["pass"] for c in criteria.values()),
    }
    if terrain_payload is not None:
        record["terrain_walk"] = terrain_payload
        record["terrain_checks"] = terrain_payload.get("checks", {})
        record["terrain_checks_missing"] = missing_terrain_checks(terrain_payload["results"])
    (tmp / "policy.json").write_text(json.dumps(record, indent=2) + "\n")
    if out.exists():
        old = out.with_name(out.name + ".old-ship")
        shutil.rmtree(old, ignore_errors=True)
        out.rename(old)
        try:
            tmp.rename(out)
        except OSError:
            old.rename(out)  # the previous policy stays
            raise
        shutil.rmtree(old)
    else:
        tmp.rename(out)
    return out


def main(argv=None) -> int:
    args = tyro.cli(Args, args=argv)
    try:
        out = ship(args)
    except (CheckpointError, OSError, ValueError, KeyError) as e:
        print(f"error: {(str(e).splitlines() or [type(e).__name__])[0]}", file=sys.stderr)
        return 2
    record = json.loads((out / "policy.json").read_text())
    for name, c in record["criteria"].items():
        print(f"{'PASS' if c['pass'] else 'FAIL'}  {name}: {c['value']:.3f}")
    for name in record["criteria_missing"]:
        print(f"MISSING  {name} (the walk eval lacks its condition)")
    for name, ok in record.get("terrain_checks", {}).items():
        print(f"{'PASS' if ok else 'FAIL'}  {name} (terrain)")
    for cond in record.get("terrain_checks_missing", []):
        print(f"MISSING  {cond} (no --terrain-json ran it)")
    print(f"shipped {out} (iteration {record['iteration']}, {record['env_steps']} env steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
