"""Study: what counts as a fall under load. Which rule ends each fallen robot, and does it walk on?

    python -m studies.fall_anatomy --checkpoint checkpoints/rl2ac_a1 --num-robots 256 --seconds 10 \
        --out benchmarks/out/fall_anatomy.json [--physics legged_gym]

Training ends an episode at the first step any of the env's fall rules fires (envs/a1/env.py
`termination`: the trunk origin below fall_height 0.12 m, the trunk tilted past tilt_limit 1 rad,
a trunk-box corner within 5 mm of the ground; legged_gym ends an episode on base contact alone).
This study runs under those rules, simulates every robot on after its fall, and measures which
rule ended whom; its measurement chose the sweeps' rule (eval.programs.EVAL_FALL_HEIGHT: the
height rule off, a robot down on trunk contact or tilt, 0 m/s from then on). It runs the conditions of the paper's experiments (heavy_load's 19 kg, leg_torque as written,
slow_motion at 0.2 m/s, payload_sweep's 15 kg, nominal) for Baseline (PD) and Proposed (RL2AC, the paper's settings) and, per group, reports:

- `first_rule`: how many fallen robots each rule ended (several on the same step count for each);
- `down`: robots that touched the ground with the trunk or tipped over at any time (what
  legged_gym and a reader would call a fall) and `low_only`: robots that the height rule alone
  ended, never down: they walk low; with their trunk height and v_x after the fall;
- `height_walking`: trunk height (median, 5-95%) of robots that never fell, after the first second;
- `vx_fallen_as_zero` against `vx_all_simulated`: the sweeps' mean v_x against the mean over all
  simulated robots, fallen or not;
- `torque`: thigh and calf |τ| (the last 1 ms substep of each policy step, the actuator's output)
  while up: 95th percentile and the share of steps at the 33.5 Nm limit.

`--physics legged_gym` runs the policy at legged_gym's training physics (PD at 200 Hz: 5 ms x 4
substeps, 5 Newton iterations) instead of the sweeps' 1 kHz (1 ms x 20, 3 iterations). Prints
and writes JSON.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import tyro

from envs.a1 import constants as a1_constants
from envs.a1 import disturbance
from envs.a1.env import EnvConfig
from eval import batch as batch_lib
from eval import io, policies, programs, sweeps

PHYSICS = {"sweeps": {}, "legged_gym": {"sim_dt": 0.005, "n_substeps": 4, "solver_iterations": 5}}
RULES = ("height", "tilt", "trunk_contact")


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy; "untrained" for a smoke run
    num_robots: int = 64
    seconds: float = 10.0
    physics: str = "sweeps"  # or "legged_gym"
    # their paper conditions (19 kg, the RF-leg torque, 0.2 m/s under the sim-to-real gap, 15 kg), with nominal
    experiments: tuple[str, ...] = ("heavy_load", "leg_torque", "slow_motion", "payload_sweep")
    seed: int = 0
    max_batch: int = 8192
    out: str = "benchmarks/out/fall_anatomy.json"


def _conditions(names) -> list[sweeps.Condition]:
    from eval import experiments

    keep = {"heavy_load": ("payload_19kg",), "leg_torque": ("rf_torque",), "slow_motion": ("cmd_0.20",),
            "payload_sweep": ("payload_+15kg",)}
    conds = [sweeps.Condition("nominal", disturbance.none(), modes=("baseline",))]
    for exp in names:
        for c in experiments.REGISTRY[exp].conditions():
            if c.name in keep.get(exp, ()):
                conds.append(dataclasses.replace(c, modes=("baseline", "proposed")))
    return conds


def record(env, in_axes):
    """Per policy step: the fall rules, trunk height, v_x and the joints' actuator torques."""

    def rec(model, state, out, alive):
        d = state.pipeline_state
        return {
            "alive": alive,
            "vx": state.obs["velocity"][:, 0],
            "trunk_height": jax.vmap(env.base_height)(d.qpos),
            "tau": d.actuator_force,  # [B, 12] of the last substep
            **{rule: state.metrics[f"termination/{rule}"] for rule in RULES},
        }

    return rec


def analyse(r: dict, dt: float, warmup: float = 1.0) -> dict:
    """The group's figures from its records (each [T, R, ...], numpy)."""
    alive = r["alive"]  # [T, R]
    T, R = alive.shape
    fell = alive[-1] < 0.5
    fall_step = np.where(fell, np.argmin(alive > 0.5, axis=0), T)  # first step not alive
    first_rule = {rule: int(sum(r[rule][fall_step[i], i] > 0.5 for i in np.flatnonzero(fell))) for rule in RULES}
    down = (r["tilt"] > 0.5).any(0) | (r["trunk_contact"] > 0.5).any(0)
    low_only = fell & ~down
    t0 = int(round(warmup / dt))
    after = np.arange(T)[:, None] >= np.maximum(fall_step, t0)[None, :]  # [T, R] after the fall (and warm-up)
    walking = ~fell

    def pct(x):
        return [round(float(v), 4) for v in np.percentile(x, [5, 50, 95])] if x.size else None

    h_low = r["trunk_height"][after & low_only[None, :]]
    v_low = r["vx"][after & low_only[None, :]]
    up = (alive > 0.5)[:, :, None] & np.ones((1, 1, 12), bool)
    tau = np.abs(r["tau"])
    thigh, calf = tau[:, :, 1::3][up[:, :, 1::3]], tau[:, :, 2::3][up[:, :, 2::3]]
    limit = a1_constants.TORQUE_LIMIT
    vx_zero = np.where(alive > 0.5, r["vx"], 0.0)[t0:].mean()
    return {
        "num_robots": int(R),
        "fall_rate": round(float(fell.mean()), 4),
        "time_to_fall_s": round(float(fall_step[fell].mean() * dt), 3) if fell.any() else None,
        "first_rule": first_rule,
        "down": int(down.sum()),
        "low_only": int(low_only.sum()),
        "low_only_height_after_fall_p5_50_95": pct(h_low),
        "low_only_vx_after_fall": round(float(v_low.mean()), 4) if v_low.size else None,
        "height_walking_p5_50_95": pct(r["trunk_height"][t0:, walking]),
        "vx_fallen_as_zero": round(float(vx_zero), 4),
        "vx_all_simulated": round(float(r["vx"][t0:].mean()), 4),
        "vx_not_down": round(float(r["vx"][t0:, ~down].mean()), 4) if (~down).any() else None,
        "torque": {
            "thigh_p95_nm": round(float(np.percentile(thigh, 95)), 2) if thigh.size else None,
            "calf_p95_nm": round(float(np.percentile(calf, 95)), 2) if calf.size else None,
            "thigh_at_limit": round(float((thigh >= 0.99 * limit).mean()), 4) if thigh.size else None,
            "calf_at_limit": round(float((calf >= 0.99 * limit).mean()), 4) if calf.size else None,
            "limit_nm": limit,
        },
    }


def main(args: Args) -> dict:
    if args.physics not in PHYSICS:
        raise SystemExit(f"error: --physics must be one of {', '.join(PHYSICS)}, got {args.physics!r}")
    policy, label = policies.resolve_or_exit(args.checkpoint)
    conds = _conditions(args.experiments)
    groups, rows = sweeps.rows(conds, args.num_robots)
    # the training env's rules, the height rule included: this study asks which of them ends whom
    config = programs.eval_config("rl2ac", "diagonal", "flat", fall_height=EnvConfig().termination.fall_height,
                                  **PHYSICS[args.physics])
    env = programs.env(config)
    steps = int(round(args.seconds / env.dt))
    chunk = sweeps.chunk_size(len(rows), args.max_batch)
    recs = []
    for start in range(0, len(rows), chunk):
        idx = [min(i, len(rows) - 1) for i in range(start, start + chunk)]
        b = batch_lib.build(env, [rows[i] for i in idx], args.seed)
        program = programs.compiled(config, b, steps, record=record)
        _, rec = program.rollout(policy, b.model, program.start(b))
        recs.append(jax.tree_util.tree_map(lambda x: np.asarray(x)[:, :min(chunk, len(rows) - start)], rec))
    rec = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=1), *recs)
    gidx = np.array([r.group for r in rows])
    results = []
    for gi, (cond, mode) in enumerate(groups):
        row = {"condition": cond.name, "mode": mode,
               **analyse(jax.tree_util.tree_map(lambda x: x[:, gidx == gi], rec), env.dt)}
        print(row, flush=True)
        results.append(row)
    payload = {"benchmark": "fall_anatomy", "args": dataclasses.asdict(args), "policy": label,
               "physics": {"sim_dt": env.config.sim.dt, "n_substeps": env.config.sim.n_substeps,
                           "solver_iterations": env.config.sim.solver_iterations},
               "fall_rules": {"fall_height": env.config.termination.fall_height, "tilt_limit": env.config.termination.tilt_limit,
                              "trunk_contact_height": env.config.termination.trunk_contact_height},
               "device": io.device_info(), "results": results}
    io.write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
