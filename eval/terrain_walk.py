"""The terrain figures of a rough-terrain policy, on the hardest tiles of the training grid.

    python -m eval.terrain_walk --checkpoint checkpoints/rl2ac_a1_rough --num-robots 256

(`python -m benchmarks.terrain_walk` runs the same.)

Deterministic policy, PD at 1 kHz (the sweeps' Original mode: no disturbance, no adaptation),
nominal robots spawned at the centre of one tile of the "mixed" grid (envs/a1/terrain.py, the
training mix) and commanded (0.5, 0, 0) m/s; the same robots on flat ground. Conditions:

- "stairs_up": the hardest stairs_up tile, 0.15 m steps (the paper's Fig. 9 stairs), 20 s. The
  robot starts on the pit's platform; it "reached the top" when its base rose the whole flight
  (`rise`, 8 steps: 1.2 m) less half a step before any fall (`eval.metrics.max_height_gain`).
- "stairs_down", "slope_up", "slope_down": the hardest tile of each, 8 s (at 0.5 m/s a robot
  stays on its 8 m tile: past the grid's last row is the 2 m border, then the hfield's edge).
- "rough": the hardest rough tile, 6 s: its noise is not zero at the tile's edge, so the step
  down to the border 4 m out is not part of the tile (8 s runs reached it and fell there).
- "flat": MuJoCo's plane (no hfield), 10 s.

The checks (eval.walk.TERRAIN_CHECKS): reached the top on stairs_up >= 0.80, fall rate on rough
<= 0.05, vx on flat >= 0.45; `checks` says which pass. 20 s on stairs is long enough to also walk off the grid's
edge after the climb, so its fall rate counts those: read `reached_top` there.

Physics: the sweeps' 1 ms x 20, with 10 Newton iterations on the grid's tiles (3 on the plane):
3 are not converged on stairs (eval/programs.py TERRAIN_SOLVER_ITERATIONS). `--solver-iterations N`
sets them everywhere; `--physics training` runs the checkpoint's training physics instead (its
config.json: sim_dt, n_substeps, solver iterations), a sim-to-sim diagnostic: the checks are made
at 1 kHz and are left out there. Writes JSON
(`--out`, atomically) and prints it.
"""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import tyro

from eval.walk import TERRAIN_CHECKS

CONDITIONS = {  # name: (tile type or None for the plane, seconds); the checked ones first
    "stairs_up": ("stairs_up", 20.0),
    "rough": ("rough", 6.0),
    "flat": (None, 10.0),
    "stairs_down": ("stairs_down", 8.0),
    "slope_up": ("slope_up", 8.0),
    "slope_down": ("slope_down", 8.0),
}
KIND = "mixed"  # the grid the rough policy trains on
COMMAND = (0.5, 0.0, 0.0)
CHECKS = TERRAIN_CHECKS  # (condition, metric, "min" or "max", bound): eval/walk.py holds them


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str = "checkpoints/rl2ac_a1_rough"
    num_robots: int = 256
    seed: int = 0
    conditions: tuple[str, ...] = tuple(CONDITIONS)
    level: int = -1  # difficulty row of the grid's tiles (-1: the hardest, where the checks are made)
    command: tuple[float, float, float] = COMMAND  # (vx, vy, yaw rate) in the body frame; the checks are at (0.5, 0, 0)
    out: str = "benchmarks/out/terrain_walk.json"
    physics: str = "sweep"  # "sweep": 1 kHz PD (the checks); "training": the checkpoint's training physics
    solver_iterations: int = 0  # Newton iterations; 0: the physics' own (sweep: 10 on the grid, eval/programs.py)


PHYSICS_FIELDS = ("sim_dt", "n_substeps", "solver_iterations", "ls_iterations")  # EnvConfig FLAT_NAMES


def physics_overrides(physics: str, checkpoint: str, solver_iterations: int = 0) -> dict:
    """EnvConfig fields for --physics: {} for "sweep"; the checkpoint's own for "training"; then
    solver_iterations when > 0."""
    import pathlib

    if solver_iterations < 0:
        raise SystemExit(f"error: --solver-iterations must be >= 1 (or 0: the physics' own), got {solver_iterations}")
    extra = {"solver_iterations": solver_iterations} if solver_iterations else {}
    if physics == "sweep":
        return extra
    if physics != "training":
        raise SystemExit(f"error: --physics must be 'sweep' or 'training', got {physics!r}")
    path = pathlib.Path(checkpoint) / "config.json"
    try:
        from envs.a1 import config as config_lib

        env = json.loads(path.read_text())["env_config"]
        recorded = env["sim"] if "sim" in env else env  # nested, or the flat names of older runs
        for f in PHYSICS_FIELDS:  # a record without them is not this run's physics
            recorded[config_lib.FLAT_NAMES[f][1] if "sim" in env else f]
        sim = config_lib.from_record(env).sim
        sim_fields = {f: getattr(sim, config_lib.FLAT_NAMES[f][1]) for f in PHYSICS_FIELDS}
        return {**sim_fields, **extra}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"error: --physics training needs {path} with env_config "
                         f"{list(PHYSICS_FIELDS)}: {type(e).__name__}: {e}") from None


def difficulty(level: int) -> float:
    """The difficulty d in [0, 1] of a row of the mixed grid (level -1: the hardest, d = 1)."""
    from envs.a1 import terrain

    if not -terrain.LEVELS <= level < terrain.LEVELS:
        raise SystemExit(f"error: --level must be in [-{terrain.LEVELS}, {terrain.LEVELS - 1}], got {level}")
    return (level % terrain.LEVELS) / (terrain.LEVELS - 1)


def flight_rise(tile_type: str, d: float = 1.0) -> float:
    """Height (m) from an "_up" pyramid tile's platform up to its rim at difficulty d (0 for the others)."""
    from envs.a1 import terrain

    if not tile_type.endswith("_up"):
        return 0.0
    centre = terrain.tile_heights(tile_type, d, np.zeros(1), np.zeros(1), terrain.TILE_SIZE,
                                  np.random.default_rng(0))
    return float(abs(centre[0]))


def checks(results: dict, command=COMMAND, physics: str = "sweep") -> dict:
    """{"stairs_up reached_top >= 0.8": true, ...} for the conditions that were run; none when
    another command than the checks' (0.5, 0, 0) or other physics than the sweeps' were given (a
    sideways climb, the training physics: diagnostics)."""
    out = {}
    if tuple(command) != COMMAND or physics != "sweep":
        return out
    for cond, metric, sense, bound in CHECKS:
        if cond in results:
            value = results[cond][metric]
            out[f"{cond} {metric} {'>=' if sense == 'min' else '<='} {bound}"] = bool(
                value >= bound if sense == "min" else value <= bound)
    return out


def evaluate(policy, args: Args, done=None) -> dict:
    """{condition: {mean_vx, vx_ci95, fall_rate, max_height_gain, reached_top, rise, n, ...}};
    done(results so far) is called after each condition (main writes the JSON there)."""
    from envs.a1 import disturbance as disturbance_lib
    from envs.a1 import terrain
    from eval import sweeps

    unknown = sorted(set(args.conditions) - set(CONDITIONS))
    if unknown:
        raise SystemExit(f"error: unknown condition(s) {unknown}; choose from {sorted(CONDITIONS)}")
    if args.num_robots < 1:
        raise SystemExit(f"error: --num-robots must be >= 1, got {args.num_robots}")
    d = difficulty(args.level)
    overrides = physics_overrides(args.physics, args.checkpoint, args.solver_iterations)
    out = {}
    for name in args.conditions:
        tile_type, seconds = CONDITIONS[name]
        cond = sweeps.Condition(name, disturbance_lib.none(), command=tuple(args.command), modes=("original",),
                                terrain=(KIND, tile_type, args.level) if tile_type else None)
        t0 = time.perf_counter()
        (g,) = sweeps.run([cond], policy, num_robots=args.num_robots, seconds=seconds, seed=args.seed,
                          progress=False, env_overrides=overrides)
        row = sweeps.summary_row(g)
        rise = round(flight_rise(tile_type, d), 4) if tile_type else 0.0
        top = g.per_robot["max_height_gain"]
        out[name] = dict(
            tile=[KIND, tile_type, args.level] if tile_type else None, seconds=seconds, n=args.num_robots,
            mean_vx=round(row["mean_vx"], 4), vx_ci95=[round(float(v), 4) for v in row["vx_ci95"]],
            fall_rate=round(row["fall_rate"], 4), time_to_fall=row["time_to_fall"],
            max_height_gain=round(float(top.mean()), 4), rise=rise,
            reached_top=round(float((top >= rise - terrain.step_height(d) / 2).mean()), 4) if rise else None,
            wall_s_with_compile=round(time.perf_counter() - t0, 1))
        print(name, out[name], flush=True)
        if done is not None:
            done(out)
    return out


def main(args: Args) -> dict:
    from eval.io import device_info, write_json
    from eval import programs
    from rl2ac_jax import policy as policy_lib
    from rl2ac_jax.checkpoint_io import CheckpointError

    overrides = physics_overrides(args.physics, args.checkpoint, args.solver_iterations)  # a bad value fails first
    physics = {"name": args.physics, "env_overrides": overrides,
               "grid_solver_iterations": overrides.get("solver_iterations", programs.TERRAIN_SOLVER_ITERATIONS)}
    try:
        policy = policy_lib.load_policy(args.checkpoint)
    except (CheckpointError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: cannot load --checkpoint {args.checkpoint}: {str(e).splitlines()[0]}") from None
    device = device_info()

    def payload(results: dict) -> dict:
        return {"benchmark": "terrain_walk", "args": dataclasses.asdict(args), "device": device,
                "physics": physics,
                "results": results, "checks": checks(results, args.command, args.physics)}

    def save(results: dict) -> None:  # after each condition: a cut-off run keeps what it measured
        write_json(args.out, payload(results))

    final = payload(evaluate(policy, args, done=save))
    print(json.dumps(final, indent=2))  # the file is the last save's
    return final


if __name__ == "__main__":
    main(tyro.cli(Args))
