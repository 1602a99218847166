"""Does a policy walk? The walking figures of a flat-ground policy, and the one copy of the
walking criteria (flat ground and terrain) that train.ship, train.evaluate, eval.terrain_walk
and benchmarks/time_to_walk_report.py read.

    python -m eval.walk --checkpoint checkpoints/rl2ac_a1 --num-robots 256 --seconds 10

(`python -m benchmarks.walk` runs the same.) Deterministic policy (actor mean, z = μ_z), PD at
1 kHz (Original mode), flat ground, one jitted eval/rollout.py program for the nominal conditions
(one batch: n robots each) and one for the randomized one:

- "vx05", "vx02", "yaw05": nominal robots (no Table II), fixed commands (0.5, 0, 0),
  (0.2, 0, 0), (0, 0, 0.5);
- "vx05_randomized": Table II randomization (payload, CoM, friction per robot; Kp / Kd / motor
  strength factors per episode), command (0.5, 0, 0).

Per condition: mean body vx / vy / yaw rate over the time after `--settle-s` while the robot is
up (robots that fall count until they fall), the fall rate (fell at any time), and n. Writes JSON
(`--out`, atomically, with the device it ran on) and prints it.

This module's top level imports no jax: train.ship reads the criteria before it loads anything.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

# condition: (command (vx, vy, yaw rate), Table II randomized)
CONDITIONS = {
    "vx05": ((0.5, 0.0, 0.0), False),
    "vx02": ((0.2, 0.0, 0.0), False),
    "yaw05": ((0.0, 0.0, 0.5), False),
    "vx05_randomized": ((0.5, 0.0, 0.0), True),
}

# The nominal commands, which the in-training walk check (train/evaluate.py) runs too.
WALK_COMMANDS = tuple((name, command) for name, (command, randomized) in CONDITIONS.items() if not randomized)

# A flat-ground policy walks when all of these hold: (name, condition, quantity, test, bound).
CRITERIA = (
    ("vx at cmd (0.5, 0, 0) >= 0.45 m/s", "vx05", "vx", lambda v: v >= 0.45),
    ("fall rate at cmd (0.5, 0, 0) <= 2%", "vx05", "fall_rate", lambda v: v <= 0.02),
    ("vx at cmd (0.2, 0, 0) within 0.05 of 0.2", "vx02", "vx", lambda v: abs(v - 0.2) <= 0.05),
    ("yaw rate at cmd (0, 0, 0.5) within 0.1 of 0.5 rad/s", "yaw05", "yaw_rate", lambda v: abs(v - 0.5) <= 0.1),
    ("fall rate under Table II randomization <= 5%", "vx05_randomized", "fall_rate", lambda v: v <= 0.05),
)

# A rough-terrain policy also passes these (eval/terrain_walk.py's conditions):
# (condition, metric, "min" or "max", bound).
TERRAIN_CHECKS = (("stairs_up", "reached_top", "min", 0.80), ("rough", "fall_rate", "max", 0.05),
                  ("flat", "mean_vx", "min", 0.45))


IN_TRAINING = ("vx05", "vx02", "yaw05")  # the conditions of the in-training check (train/evaluate.py)


def passes_in_training(check: dict) -> bool:
    """Whether one in-training walk check ({"walk/<condition>/<quantity>": value} as train logs
    it, the prefix optional; fall_rate logged as "fall") meets the CRITERIA of its conditions."""
    def value(cond: str, key: str) -> float:
        name = f"{cond}/{'fall' if key == 'fall_rate' else key}"
        return float(check[f"walk/{name}"] if f"walk/{name}" in check else check[name])

    return all(test(value(cond, key)) for _, cond, key, test in CRITERIA if cond in IN_TRAINING)


def check_criteria(walk: dict) -> dict:
    """{criterion: {"value", "pass"}} for the conditions present in walk (eval.walk results);
    a criterion whose condition or quantity is absent is missing from the result."""
    out = {}
    for name, cond, key, test in CRITERIA:
        if key in walk.get(cond, {}):
            value = float(walk[cond][key])
            out[name] = {"value": value, "pass": bool(test(value))}
    return out


# rl2ac_jax.policy.DEFAULT_CHECKPOINT (that module imports jax)
DEFAULT_CHECKPOINT = pathlib.Path(__file__).resolve().parent.parent / "checkpoints" / "rl2ac_a1"


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str = str(DEFAULT_CHECKPOINT)
    num_robots: int = 256
    seconds: float = 10.0
    settle_s: float = 1.0  # not averaged: the robot starts standing
    seed: int = 0
    conditions: tuple[str, ...] = tuple(CONDITIONS)
    out: str = "benchmarks/out/walk.json"


def summarize(rec, names, n: int, settle: int) -> dict:
    """{name: {vx, vy, yaw_rate, fall_rate}} of a rollout whose robots are the conditions `names`
    one after the other, n each (robot j of condition i at column i n + j). rec: the rollout's
    records with alive, v_body [T, B, 3] and w_z [T, B]; the means are over the steps from
    `settle` on while a robot is up, then over its condition's robots."""
    import numpy as np

    alive = np.asarray(rec.alive)  # [T, B]
    use = alive * (np.arange(alive.shape[0]) >= settle)[:, None]
    count = np.maximum(use.sum(0), 1.0)  # [B]
    per_robot = lambda x: (np.asarray(x) * use).sum(0) / count  # noqa: E731  [B]
    vx, vy, wz = per_robot(rec.v_body[..., 0]), per_robot(rec.v_body[..., 1]), per_robot(rec.w_z)
    out = {}
    for i, name in enumerate(names):
        robots = slice(i * n, (i + 1) * n)
        out[name] = dict(vx=round(float(vx[robots].mean()), 4), vy=round(float(vy[robots].mean()), 4),
                         yaw_rate=round(float(wz[robots].mean()), 4),
                         fall_rate=round(float(1.0 - alive[-1, robots].mean()), 4))
    return out


def evaluate(policy, args: Args, after_each=None) -> dict:
    """{condition: {vx, vy, yaw_rate, fall_rate, n, command}} for the conditions in args;
    after_each(results so far) runs after each rollout (main writes the JSON there, so a run cut
    short keeps the conditions it finished). The nominal conditions run as one batch (n robots
    each, the same n robots, with their own commands: one program, and on a GPU about the time of
    one); the randomized one as another."""
    import time

    import jax
    import jax.numpy as jnp

    from envs.a1.env import A1Env, VmapEnv, training_env
    from eval import rollout as rollout_lib

    unknown = sorted(set(args.conditions) - set(CONDITIONS))
    if unknown:
        raise SystemExit(f"error: unknown condition(s) {unknown}; choose from {sorted(CONDITIONS)}")
    env = A1Env(law="rl2ac", auto_reset=False, episode_length=10**9, randomize_actuator=False)
    env_rand = A1Env(law="rl2ac", auto_reset=False, episode_length=10**9)
    steps, settle = int(round(args.seconds / env.dt)), int(round(args.settle_s / env.dt))
    n = args.num_robots
    key = jax.random.PRNGKey(args.seed)
    keys = jax.random.split(key, n)
    batches = [[c for c in args.conditions if not CONDITIONS[c][1]], [c for c in args.conditions if CONDITIONS[c][1]]]
    out = {}
    for names in (b for b in batches if b):
        randomized = CONDITIONS[names[0]][1]
        e = env_rand if randomized else env
        B = n * len(names)
        # Table II: one randomized model per robot (the randomized batch is that one condition)
        venv = training_env(e, B, jax.random.fold_in(key, 1)) if randomized else VmapEnv(e)
        command = jnp.repeat(jnp.asarray([CONDITIONS[c][0] for c in names], jnp.float32), n, axis=0)  # [B, 3]
        state = jax.jit(lambda k, cm: venv.reset(k, command=cm, adapt=jnp.zeros(B)))(
            jnp.tile(keys, (len(names), 1)), command)
        run = rollout_lib.make_rollout(e, venv.in_axes, steps)
        t0 = time.perf_counter()
        _, rec = jax.block_until_ready(run(policy, venv.model, state))
        seconds = time.perf_counter() - t0
        for name, figures in summarize(rec, names, n, settle).items():
            out[name] = dict(command=list(CONDITIONS[name][0]), randomized=randomized, n=n, seconds=args.seconds,
                             **figures, wall_s_with_compile=round(seconds, 1), batch=names)
            print(name, out[name], flush=True)
        if after_each is not None:
            after_each(out)
    return out


def payload(args: Args, results: dict, device: dict) -> dict:
    return {"benchmark": "walk", "args": dataclasses.asdict(args), "device": device, "results": results}


def main(args: Args) -> dict:
    from eval.io import device_info, write_json
    from rl2ac_jax import policy as policy_lib

    policy = policy_lib.load_policy(args.checkpoint)
    device = device_info()
    save = lambda results: write_json(args.out, payload(args, results, device))  # noqa: E731
    final = payload(args, evaluate(policy, args, after_each=save), device)
    write_json(args.out, final)
    print(json.dumps(final, indent=2))
    return final


if __name__ == "__main__":
    import tyro

    from rl2ac_jax import compile_cache

    args = tyro.cli(Args)
    compile_cache.enable()
    main(args)
