"""Section IV of the paper as an experiment: what the PD error (a - q) encodes, and Eq. (7).

    python -m eval --experiment mechanism --checkpoint untrained --num-robots 2 --seconds 0.4

Part A (Section IV-A, Fig. 2-3). The policy walks with PD (Eq. 2, no disturbance) under several
commands (COMMANDS: forward speeds, turning) on flat ground. Each policy step (50 Hz) records,
per joint, the action a, the joint angle q, the CENet's q_r, tau_e = Kp (a - q) and the contact
torque tau_m, and per foot its stance flag and contact force. From these: Fig. 2 (a vs q over two
gait cycles, stance shaded), Fig. 3 (normalized tau_e vs tau_m per joint, per command) and per
joint and phase the tracking gap |a - q| and the agreement of tau_e with tau_m (correlation,
slope / offset / R^2 of the linear fit tau_m ~ k tau_e + b, and R^2 of tau_m ~ tau_e itself).

Part B (Section V-B, Eq. 7). Under each disturbance of the experiments (`disturbances`: the 19 kg
payload and 10 kg, the RF-leg torque as written and with its hip part mirrored, the 3 kg dumbbell
0.3 m to the right) at [0.5, 0, 0] the policy walks
with PD (baseline) and with RL2AC (proposed). Per joint, over stance samples, a least-squares fit
through the origin Delta_tau ~ K_u (a - q_r) gives K_u and its quality (uncentered R^2, the
fraction of sum Delta_tau^2 explained, and the correlation); it is compared with the K_hat that
RL2AC reaches (mean over the last quarter of the run) and with the compensation K_hat phi that
RL2AC actually applies.

The layers: the contact torque tau_m = - sum_c J_c^T f_c is decoded in the model layer
(envs/a1/contact.py, its sign and its checks against MuJoCo C there); this module runs the
shared rollout (eval/rollout.py, programs from eval/programs.py, the batch from eval/batch.py)
with its own per-step record (MechRecord), and does its statistics (eval/mechanism_stats.py:
stance / swing, Delta_tau and the fits, defined there) and its figures and tables
(eval/mechanism_report.py) from those records alone.

- Sampling: once per policy step, after its 20 substeps. a, q_r are that step's; q, q' the state
  after it; forces, contacts, Jacobians and bias come from the `forward` of the step's last
  substep, i.e. 1 ms before q (mjx.step computes them before integrating; envs/a1/model.py).
- Robots: nominal actuator (no Table II Kp / Kd / strength factors, so tau_e is exactly the P
  part of the torque sent to the motors), random initial joint angles and heading, observation
  noise as in training. Paired: robot i of every group starts the same (eval/batch.py), so the
  baseline and proposed robots of a disturbance differ by the adaptation alone. The first
  `warmup` seconds (min(1 s, seconds / 4)) and everything after a robot's fall are left out.

Results with the untrained policy (`--checkpoint untrained`) exercise the pipeline only and say
nothing about the paper's claims; results.json and table.md name the policy that ran.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Sequence

import jax
import numpy as np
from flax import struct

from envs.a1 import constants as a1_constants
from envs.a1 import contact as contact_lib
from envs.a1 import disturbance as disturbance_lib
from envs.a1 import model as a1_model
from eval import batch as batch_lib
from eval import conditions
from eval import io, programs
from eval import mechanism_report as report
from eval import mechanism_stats as stats
from eval import rollout as rollout_lib
from eval.mechanism_stats import JOINTS, PHASE_BINS
from rl2ac_jax import controller as ctrl_lib

NAME = "mechanism"
DEFAULT_SECONDS = 6.0

# Part A: commands (vx, vy, yaw rate) inside the env's command ranges (EnvConfig).
COMMANDS = (
    ("fwd_0.2", (0.2, 0.0, 0.0)),
    ("fwd_0.5", (0.5, 0.0, 0.0)),
    ("fwd_0.8", (0.8, 0.0, 0.0)),
    ("turn_left", (0.3, 0.0, 0.5)),
    ("turn_right", (0.3, 0.0, -0.5)),
)
REFERENCE = "fwd_0.5"  # the nominal robot for Part B and the command of Fig. 2
EQ7_COMMAND = (0.5, 0.0, 0.0)  # the paper's disturbance experiments walk at [0.5, 0, 0]


def disturbances():
    """Part B: the disturbances of the heavy_load, leg_torque and lateral_torque experiments, and
    beside the two that every robot falls under within 0.8 s (19 kg, the RF torque as written:
    RESULTS.md), the two of the same kind it walks under, so Eq. (7) has stance samples to fit:
    10 kg (payload_sweep's margin) and the RF torque with its hip part mirrored."""
    names = ("payload_19kg", "payload_10kg", "rf_torque", "rf_torque_hip_mirrored", "dumbbell_3kg_right")
    return tuple((n, conditions.disturbance(n), ctrl_lib.PAPER_SETTINGS[conditions.DISTURBANCES[n][1]]) for n in names)


# ---- the record ----------------------------------------------------------------------------------


@struct.dataclass
class MechRecord:
    """Per policy step and robot; a rollout stacks these to [T, B, ...]."""

    a: jax.Array  # [12] joint targets q_default + 0.25 clip(action)
    q: jax.Array  # [12]
    qd: jax.Array  # [12]
    q_ref: jax.Array  # [12] q_r (absolute)
    kp: jax.Array  # [] the robot's Kp (Table II factor x EnvConfig.kp)
    tau_m: jax.Array  # [12] - J^T F (envs/a1/contact.py)
    bias: jax.Array  # [12] qfrc_bias of the joints (the leg's gravity + Coriolis)
    force: jax.Array  # [4, 3] ground force on each foot, world
    contact: jax.Array  # [4] foot contact flags
    k_hat: jax.Array  # [12] K_hat (its diagonal for "full")
    tau_comp: jax.Array  # [12] RL2AC compensation of the last substep
    vx: jax.Array  # [] body-frame forward velocity
    w_z: jax.Array  # [] yaw rate
    alive: jax.Array  # [] 1 until the robot first falls


def record(env, in_axes):
    """The record factory of rollout.make_rollout: (model, state, out, alive) -> MechRecord [B, ...]."""
    ids = env.ids
    per_robot = jax.vmap(
        lambda m, d: (contact_lib.contact_torque(m, d, ids), a1_model.foot_contact(m, d, ids=ids)),
        in_axes=(in_axes, 0))

    def rec(model, state, out, alive):
        d, ctrl = state.pipeline_state, state.info["ctrl"]
        (force, tau_m), contact = per_robot(model, d)
        return MechRecord(
            a=rollout_lib.joint_targets(env, out),
            q=d.qpos[:, ids.qpos_adr],
            qd=d.qvel[:, ids.qvel_adr],
            q_ref=out.q_ref,
            kp=env.config.kp * state.info["actuator"].kp_factor,
            tau_m=tau_m,
            bias=d.qfrc_bias[:, ids.qvel_adr],
            force=force,
            contact=contact,
            k_hat=rollout_lib.k_hat_diagonal(ctrl),
            tau_comp=ctrl.tau_comp,
            vx=state.obs["velocity"][:, 0],
            w_z=d.qvel[:, 5],
            alive=alive,
        )

    return rec


# ---- the groups and their rollout ----------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Group:
    """One (condition, mode) of robots."""

    name: str
    mode: str  # "original" (PD, no disturbance), "baseline" (PD, disturbed), "proposed" (RL2AC)
    command: tuple
    disturbance: disturbance_lib.Disturbance
    settings: dict
    part: str  # "commands" (Part A) or "eq7" (Part B)


def groups() -> list[Group]:
    gs = [Group(n, "original", cmd, disturbance_lib.none(), dict(ctrl_lib.PAPER_SETTINGS["heavy_load"]), "commands")
          for n, cmd in COMMANDS]
    for name, dist, settings in disturbances():
        for mode in ("baseline", "proposed"):
            gs.append(Group(name, mode, EQ7_COMMAND, dist, dict(settings), "eq7"))
    return gs


def env_config(variant: str = "diagonal"):
    """RL2AC on flat ground with the nominal actuator (tau_e is exactly the P part of the torque)."""
    return programs.eval_config("rl2ac", variant, randomize_actuator=False)


def rows(gs: Sequence[Group], num_robots: int) -> list[batch_lib.Row]:
    """num_robots rows per group, group by group; "original" robots carry no disturbance. Robot i
    of every group is the same robot (batch.robot_keys: paired)."""
    return [batch_lib.Row(gi, g.disturbance if g.mode != "original" else disturbance_lib.none(), g.command,
                          adapt=g.mode == "proposed", settings=g.settings, robot=i)
            for gi, g in enumerate(gs) for i in range(num_robots)]


def simulate(policy, gs: Sequence[Group], num_robots: int, seconds: float, seed: int = 0, variant: str = "diagonal"):
    """All groups x num_robots robots in one jitted rollout -> (MechRecord of numpy [T, B, ...], group
    index per robot [B], dt)."""
    config = env_config(variant)
    env = programs.env(config)
    rs = rows(gs, num_robots)
    steps = max(1, int(round(seconds / env.dt)))
    b = batch_lib.build(env, rs, seed)
    program = programs.compiled(config, b, steps, record)
    _, rec = program.rollout(policy, b.model, program.start(b))
    return jax.tree_util.tree_map(np.asarray, rec), np.array([r.group for r in rs]), env.dt


# ---- the experiment ------------------------------------------------------------------------------

PAPER = ("qualitative only: in stance q does not track a while in swing it does (Fig. 2); normalized "
         "τ_e = Kp(a − q) 'can well approximate' normalized τ_m = JᵀF under every command (Fig. 3); "
         "Eq. (7) Δτ ≈ K_u(a − q_r) is assumed, not measured")
METHOD = dict(
    tau_e=f"Kp (a - q), Kp = {a1_constants.KP:g} (the env's, nominal actuator), sampled after each 50 Hz policy step",
    tau_m="-sum_c J_c^T f_c: f_c ground force on the foot (mjx support.contact_force), J_c translational "
          "Jacobian of the contact point on the foot body w.r.t. qvel[6:18] (mjx support.jac); the joint "
          "torque that holds the contact force (static stance: Kp(a-q) - Kd qd = tau_m + qfrc_bias)",
    stance="foot contact flag (contact distance < 1 mm, envs.a1.model.foot_contact)",
    dtau="joint torque disturbance: -tau_d; payload: tau_m - nominal tau_m at the same stance phase",
    k_u_fit="least squares through the origin per joint over stance samples; r2 uncentered",
    k_hat_final="mean K_hat (diagonal) over the last quarter of the run, stance samples of alive robots",
)


def analyse(rec, gidx, gs: Sequence[Group], t0: int, dt: float) -> dict:
    """The payload's statistics from the records alone: rows, pooled, per_joint, eq7."""
    robots = [np.flatnonzero(gidx == gi) for gi in range(len(gs))]
    per_joint = []
    for g, r in zip(gs, robots):
        per_joint += stats.joint_stats(rec, r, t0, g.name, g.mode)
    return dict(rows=[stats.group_summary(rec, r, t0, dt, g) for g, r in zip(gs, robots)],
                pooled=stats.pooled_stats(rec, gidx, gs, t0), per_joint=per_joint,
                eq7=stats.eq7_rows(rec, gidx, gs, t0, EQ7_COMMAND))


def _figures(rec, gidx, gs, t0, dt, out: Path, label: str, eq7) -> int:
    """Fig. 2, Fig. 3 per command, the scatter and the Eq. (7) bars; returns Fig. 2's robot."""
    ref = next(gi for gi, g in enumerate(gs) if g.name == REFERENCE)
    robot0 = int(np.flatnonzero(gidx == ref)[0])
    report.figure_a_vs_q(rec, robot0, t0, dt, out / "fig2_a_vs_q.png",
                         f"a vs q over two gait cycles, command {REFERENCE} (Fig. 2); policy: {label}")
    for gi, g in enumerate(gs):
        if g.part == "commands":
            r0 = int(np.flatnonzero(gidx == gi)[0])
            report.figure_tau(rec, r0, t0, dt, out / f"fig3_tau_{g.name}.png",
                              f"normalized τ_e vs τ_m, command {g.name} {g.command} (Fig. 3); policy: {label}")
    report.figure_scatter(rec, gidx, gs, t0, out / "fig3_scatter.png",
                          f"τ_m vs τ_e in stance, all commands; policy: {label}")
    report.figure_eq7(eq7, out / "eq7_gains.png", f"Eq. (7): fitted K_u vs RL2AC's K̂; policy: {label}")
    return robot0


def run_mechanism(policy, policy_label: str, out, num_robots: int = 8, seconds: float = DEFAULT_SECONDS,
                  seed: int = 0, variant: str = "diagonal") -> dict:
    """Runs both parts, writes OUT/results.json, table.md, CSVs and PNGs; returns the payload."""
    out = Path(out)
    gs = groups()
    t_start = time.perf_counter()
    rec, gidx, dt = simulate(policy, gs, num_robots, seconds, seed, variant)
    sim_s = time.perf_counter() - t_start
    warmup = min(1.0, seconds / 4)
    t0 = int(round(warmup / dt))
    results = analyse(rec, gidx, gs, t0, dt)
    robot0 = _figures(rec, gidx, gs, t0, dt, out, policy_label, results["eq7"])
    settings = dict(seconds=seconds, warmup_s=warmup, num_robots=num_robots, seed=seed, variant=variant,
                    policy=policy_label, terrain="flat", sample_rate_hz=1.0 / dt, wall_s=None,
                    simulate_s=round(sim_s, 2), commands={n: list(cm) for n, cm in COMMANDS}, phase_bins=PHASE_BINS,
                    paired=True,  # robot i of every group is the same robot (eval/batch.py)
                    device=io.device_info())
    payload = dict(experiment=NAME, paper=PAPER, settings=settings, method=METHOD, joints=JOINTS, **results)
    report.write_csvs(out, payload, rec, robot0, t0, dt)
    settings["wall_s"] = round(time.perf_counter() - t_start, 2)
    io.write_json(out / "results.json", payload)
    io.write_text(out / "table.md", "\n".join(report.markdown(payload, [n for n, _ in COMMANDS])) + "\n")
    return payload


def run(args) -> dict:
    """The `python -m eval --experiment mechanism` runner (Experiment.run)."""
    from eval import policies

    policy, label = policies.resolve_or_exit(args.checkpoint)
    seconds = args.seconds if args.seconds is not None else DEFAULT_SECONDS
    num_robots = args.num_robots or 8
    out = Path(args.out) / NAME
    payload = run_mechanism(policy, label, out, num_robots=num_robots, seconds=seconds, seed=args.seed,
                            variant=args.variant)
    pooled = {(r["phase"], r["joint"]): r for r in payload["pooled"]}
    print(f"mechanism ({label}): stance corr(τ_e, τ_m) per joint: "
          + ", ".join(f"{j} {report.fmt(pooled[('stance', j)]['corr'])}" for j in JOINTS))
    print(f"wrote {out}/ (results.json, table.md, CSVs, PNGs) in {payload['settings']['wall_s']:.1f} s")
    return payload
