"""Section IV of the paper as an experiment: what the PD error (a - q) encodes, and Eq. (7).

    python -m eval --experiment mechanism --checkpoint untrained --num-robots 2 --seconds 0.4

Part A (Section IV-A, Fig. 2-3). The policy walks with PD (Eq. 2, no disturbance) under several
commands (COMMANDS: forward speeds, turning) on flat ground. Each policy step (50 Hz) records,
per joint, the action a, the joint angle q, the CENet's q_r, tau_e = Kp (a - q) and the contact
torque tau_m, and per foot its stance flag and contact force. From these: Fig. 2 (a vs q over two
gait cycles, stance shaded), Fig. 3 (normalized tau_e vs tau_m per joint, per command) and per
joint and phase the tracking gap |a - q| and the agreement of tau_e with tau_m (correlation,
slope / offset / R^2 of the linear fit tau_m ~ k tau_e + b, and R^2 of tau_m ~ tau_e itself).

Part B (Section V-B, Eq. 7). Under each disturbance of the experiments (DISTURBANCES: the 19 kg
payload, the RF-leg torque, the 3 kg dumbbell 0.3 m to the right) at [0.5, 0, 0] the policy walks
with PD (baseline) and with RL2AC (proposed). Per joint, over stance samples, a least-squares fit
through the origin Delta_tau ~ K_u (a - q_r) gives K_u and its quality (uncentered R^2, the
fraction of sum Delta_tau^2 explained, and the correlation); it is compared with the K_hat that
RL2AC reaches (mean over the last quarter of the run) and with the compensation K_hat phi that
RL2AC actually applies.

Definitions and conventions (all per joint, joint order FR, FL, RR, RL x hip, thigh, calf):

- Contact torque tau_m. For every foot-ground contact c, f_c is the force the ground exerts on
  the foot (world frame), decoded from MJX's efc_force with mujoco.mjx's `support.contact_force`
  exactly as envs.a1.model.foot_contact_forces does, and J_c [3, 12] is the translational
  Jacobian of the contact point (MJX's contact `pos`, on the foot sphere's surface) as a point of
  the foot body, w.r.t. the 12 joint velocities (`support.jac`: the columns qvel[6:18] of the
  [nv, 3] Jacobian). The kinematic tree makes J_c zero outside the foot's own leg, so a foot's
  force only loads its own hip, thigh and calf. Then

      tau_m = - sum_c J_c^T f_c .

  Sign: MuJoCo's joint rows read  M q'' + bias = tau_motor + sum_c J_c^T f_c , so in static
  stance  Kp (a - q) - Kd q' = bias - sum_c J_c^T f_c = G_leg + tau_m . tau_m is therefore the
  joint torque the motors must produce to hold the contact force (equivalently J^T F with F the
  force the foot exerts on the ground), the paper's Eq. (3) with "- J^T F" on the dynamics side;
  with this sign the paper's claim "tau_e ~ tau_m" is the statement tested (correlation +1,
  slope 1). The leg's own gravity/Coriolis term `bias` (qfrc_bias) is recorded too, and the
  agreement with tau_m + bias is reported as well (`r2_identity_with_bias`). By construction
  sum_c J_c^T f_c equals MuJoCo's qfrc_constraint[6:18] when only the feet touch and no joint
  limit is active (tests/test_mechanism.py checks it against MuJoCo C).
- Sampling: once per policy step, after its 20 substeps. a, q_r are that step's; q, q' the state
  after it; forces, contacts, Jacobians and bias come from the `forward` of the step's last
  substep, i.e. 1 ms before q (mjx.step computes them before integrating; envs/a1/model.py).
- Stance / swing: a joint is in stance when its foot's contact flag is 1 (model.foot_contact:
  contact distance < 1 mm, the flag the RL2AC controller gates on); swing otherwise. In swing
  tau_m = 0 by construction (no contact force), so correlations there are undefined ("—").
  A 1 ms sample at a touch-down can catch the landing impact (contact forces of hundreds of N
  for a few ms) that the 50 Hz PD error cannot follow; "stance_after_touchdown" repeats the
  stance statistics without each stance run's first sample.
- Robots: nominal actuator (no Table II Kp / Kd / strength factors, so tau_e is exactly the P
  part of the torque sent to the motors), random initial joint angles and heading, observation
  noise as in training. The first `warmup` seconds (min(1 s, seconds / 4)) and everything after a
  robot's fall are left out.
- Delta_tau of Eq. (7): the extra joint torque the disturbance demands of the motors (so that
  the ideal compensation is K_hat phi = Delta_tau; controller.py: tau = K_hat^T phi + PD):
  * a joint torque disturbance tau_d (qfrc_applied, the RF-leg torque): Delta_tau = - tau_d,
    known exactly (the motors must cancel it);
  * a payload: the joint rows of the dynamics of a leg do not contain the trunk, so the load
    reaches the joints only through the contact forces: Delta_tau = tau_m - tau_m_nominal(phase),
    the contact torque of the disturbed robot minus the nominal robot's (same command, PD, no
    disturbance) mean contact torque at the same stance phase (fraction of the stance interval
    elapsed, PHASE_BINS bins; samples of stance intervals cut by the window's ends, or bins the
    nominal robots never visit, use the nominal mean over all stance samples).
  A disturbance with both parts gets the sum.

Results with the untrained policy (`--checkpoint untrained`) exercise the pipeline only and say
nothing about the paper's claims; results.json and table.md name the policy that ran.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco.mjx._src import support as mjx_support

from envs.a1 import constants as c
from envs.a1 import disturbance as D
from envs.a1 import model as a1_model
from envs.a1.env import A1Env, VmapEnv
from eval import io, metrics, plots
from eval import rollout as rollout_lib
from rl2ac_jax import controller as ctrl_lib

NAME = "mechanism"
DEFAULT_SECONDS = 6.0
PHASE_BINS = 5  # stance-phase bins for the payload's matched nominal contact torque
JOINTS = [f"{leg}_{j}" for leg in c.LEG_NAMES for j in ("hip", "thigh", "calf")]
PHASES = ("stance", "stance_after_touchdown", "swing")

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
    """Part B: the disturbances of the heavy_load, leg_torque and lateral_torque experiments."""
    s = ctrl_lib.PAPER_SETTINGS
    return (
        ("payload_19kg", D.payload(19.0), s["heavy_load"]),
        ("rf_torque", D.leg_torque("FR"), s["leg_torque"]),
        ("dumbbell_3kg_right", D.payload(3.0, (0.0, -0.3, 0.0)), s["lateral_torque"]),
    )


# ---- the contact torque J^T F ------------------------------------------------------------------


def _foot_of_contacts(mjx_model, data, ids):
    """(match [4, ncon] foot k - ground, sign [ncon] +1 where the foot is geom2, body [ncon])."""
    con = data._impl.contact
    feet = jnp.asarray(ids.foot_geoms)
    g1, g2 = con.geom[:, 0], con.geom[:, 1]
    ground = (g1 == ids.floor_geom) | (g2 == ids.floor_geom)
    match = ((g1[None] == feet[:, None]) | (g2[None] == feet[:, None])) & ground[None]  # [4, ncon]
    foot_is_2 = (g2[:, None] == feet[None]).any(-1)
    sign = jnp.where(foot_is_2, 1.0, -1.0)
    body = jnp.asarray(mjx_model.geom_bodyid)[jnp.where(foot_is_2, g2, g1)]
    return match, sign, body


def contact_terms(mjx_model, data, ids: Optional[a1_model.A1Ids] = None):
    """Per contact: force on the foot [ncon, 3] (world, 0 for non-foot contacts: a knee sphere on
    the ground is not part of the paper's J^T F of the feet), J [ncon, 3, 12]
    (translational Jacobian of the contact point on the foot body w.r.t. the 12 joint dofs) and
    the foot-ground match [4, ncon]. jittable, vmappable."""
    ids = ids or a1_model.default_ids()
    con = data._impl.contact
    ncon = con.dist.shape[0]
    match, sign, body = _foot_of_contacts(mjx_model, data, ids)
    on_geom2 = jnp.stack([mjx_support.contact_force(mjx_model, data, i, to_world_frame=True)[:3] for i in range(ncon)])
    force = on_geom2 * (sign * match.any(0))[:, None]
    jacp = jax.vmap(lambda p, b: mjx_support.jac(mjx_model, data, p, b)[0])(con.pos, body)  # [ncon, nv, 3]
    jac = jnp.swapaxes(jacp[:, jnp.asarray(ids.qvel_adr), :], 1, 2)  # [ncon, 3, 12]
    return force, jac, match


def contact_torque(mjx_model, data, ids: Optional[a1_model.A1Ids] = None):
    """(F [4, 3], tau_m [12]): the ground's force on each foot (world, N) and the contact torque
    tau_m = - sum_c J_c^T f_c (Nm), the joint torque that holds the contact forces (module doc)."""
    force, jac, match = contact_terms(mjx_model, data, ids)
    feet = match.astype(force.dtype) @ force  # [4, 3]
    tau_m = -jnp.einsum("cxj,cx->j", jac, force)
    return feet, tau_m


# ---- the rollout ---------------------------------------------------------------------------------


@struct.dataclass
class MechRecord:
    """Per policy step and robot; a rollout stacks these to [T, B, ...]."""

    a: jax.Array  # [12] joint targets q_default + 0.25 clip(action)
    q: jax.Array  # [12]
    qd: jax.Array  # [12]
    q_ref: jax.Array  # [12] q_r (absolute)
    kp: jax.Array  # [] the robot's Kp (Table II factor x EnvConfig.kp)
    tau_m: jax.Array  # [12] - J^T F
    bias: jax.Array  # [12] qfrc_bias of the joints (the leg's gravity + Coriolis)
    force: jax.Array  # [4, 3] ground force on each foot, world
    contact: jax.Array  # [4] foot contact flags
    k_hat: jax.Array  # [12] K_hat (its diagonal for "full")
    tau_comp: jax.Array  # [12] RL2AC compensation of the last substep
    vx: jax.Array  # [] body-frame forward velocity
    w_z: jax.Array  # [] yaw rate
    alive: jax.Array  # [] 1 until the robot first falls


def make_rollout(env: A1Env, in_axes, num_steps: int):
    """jit((policy, model, state) -> MechRecord [T, B, ...]): eval/rollout.py with this record."""
    ids = env.ids
    per_robot = jax.vmap(
        lambda m, d: (contact_torque(m, d, ids), a1_model.foot_contact(m, d, ids=ids)), in_axes=(in_axes, 0))

    def record(model, state, out, alive):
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

    run = rollout_lib.make_rollout(env, in_axes, num_steps, record)
    return jax.jit(lambda policy, model, state: run(policy, model, state)[1])


@dataclasses.dataclass(frozen=True)
class Group:
    """One (condition, mode) of robots."""

    name: str
    mode: str  # "original" (PD, no disturbance), "baseline" (PD, disturbed), "proposed" (RL2AC)
    command: tuple
    disturbance: D.Disturbance
    settings: dict
    part: str  # "commands" (Part A) or "eq7" (Part B)


def groups() -> list[Group]:
    gs = [Group(n, "original", cmd, D.none(), dict(ctrl_lib.PAPER_SETTINGS["heavy_load"]), "commands")
          for n, cmd in COMMANDS]
    for name, dist, settings in disturbances():
        for mode in ("baseline", "proposed"):
            gs.append(Group(name, mode, EQ7_COMMAND, dist, dict(settings), "eq7"))
    return gs


_ENVS: dict = {}
_PROGRAMS: dict = {}


def _env(variant: str) -> A1Env:
    if variant not in _ENVS:
        _ENVS[variant] = A1Env(controller="rl2ac", variant=variant, auto_reset=False, episode_length=10**9,
                               randomize_actuator=False)
    return _ENVS[variant]


def simulate(policy, gs: Sequence[Group], num_robots: int, seconds: float, seed: int = 0, variant: str = "diagonal"):
    """All groups x num_robots robots in one jitted rollout -> (MechRecord of numpy [T, B, ...], group
    index per robot [B], dt)."""
    env = _env(variant)
    rows = [(gi, g) for gi, g in enumerate(gs) for _ in range(num_robots)]
    B = len(rows)
    steps = max(1, int(round(seconds / env.dt)))
    dists = D.stack([g.disturbance if g.mode != "original" else D.none() for _, g in rows])
    base = env.ctrl_params
    params = base.replace(
        kappa=jnp.asarray([g.settings["kappa"] for _, g in rows], jnp.float32),
        lambda0=jnp.asarray([g.settings["lambda0"] for _, g in rows], jnp.float32),
        k0=jnp.asarray([g.settings["k0"] for _, g in rows], jnp.float32),
    )
    axes = ctrl_lib.vmap_axes(params, "kappa", "lambda0", "k0")
    model, in_axes = D.batch_model(env.mjx_model, dists)
    command = jnp.asarray([g.command for _, g in rows], jnp.float32)
    adapt = jnp.asarray([1.0 if g.mode == "proposed" else 0.0 for _, g in rows], jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(seed), B)
    key = (variant, steps)
    if key not in _PROGRAMS:  # built once per process (PITFALLS.md: jit the batched reset)
        reset = jax.jit(lambda m, k, d, p, cm, ad: VmapEnv(env, m, in_axes).reset(k, d, p, axes, cm, ad))
        _PROGRAMS[key] = (reset, make_rollout(env, in_axes, steps))
    reset_fn, rollout_fn = _PROGRAMS[key]
    state = reset_fn(model, keys, dists, params, command, adapt)
    rec = jax.tree_util.tree_map(np.asarray, rollout_fn(policy, model, state))
    return rec, np.array([gi for gi, _ in rows]), env.dt


# ---- analysis (numpy) ----------------------------------------------------------------------------


def stance_mask(contact) -> np.ndarray:
    """Foot contacts [..., 4] -> per-joint stance [..., 12] bool (a joint is in its leg's phase)."""
    return np.repeat(np.asarray(contact) > 0.5, 3, axis=-1)


def touchdown_mask(contact) -> np.ndarray:
    """Contacts [T, ..., 4] -> [T, ..., 4] bool: the first sample of each stance run after a swing
    (a touch-down; such a sample can catch the impact force of the landing). False at t = 0."""
    on = np.asarray(contact) > 0.5
    td = np.zeros_like(on)
    td[1:] = on[1:] & ~on[:-1]
    return td


def stance_phase(contact) -> np.ndarray:
    """Fraction of the stance interval elapsed, contact [T, ...] -> [T, ...] in [0, 1).

    For a stance run of L samples starting at s, sample t gets (t - s) / L. NaN in swing and in
    runs cut by the window (touching the first or last sample), whose length is unknown.
    """
    on = np.asarray(contact) > 0.5
    T = on.shape[0]
    since = np.zeros(on.shape, np.int64)
    until = np.zeros(on.shape, np.int64)
    cut_start = np.zeros(on.shape, bool)
    cut_end = np.zeros(on.shape, bool)
    for t in range(T):
        if t == 0:
            cut_start[t] = on[t]
        else:
            since[t] = np.where(on[t] & on[t - 1], since[t - 1] + 1, 0)
            cut_start[t] = on[t] & np.where(on[t - 1], cut_start[t - 1], False)
    for t in range(T - 1, -1, -1):
        if t == T - 1:
            cut_end[t] = on[t]
        else:
            until[t] = np.where(on[t] & on[t + 1], until[t + 1] + 1, 0)
            cut_end[t] = on[t] & np.where(on[t + 1], cut_end[t + 1], False)
    phase = since / (since + until + 1.0)
    return np.where(on & ~cut_start & ~cut_end, phase, np.nan)


def _valid(rec, robots, t0) -> np.ndarray:
    """[T, R] samples counted: after warmup, alive."""
    alive = rec.alive[:, robots] > 0.5
    alive[:t0] = False
    return alive


def _corr(x, y) -> Optional[float]:
    if x.size < 3 or np.std(x) < 1e-9 or np.std(y) < 1e-9:
        return None
    return float(np.corrcoef(x, y)[0, 1])


def agreement(tau_e, tau_m) -> dict:
    """How well tau_e (x) stands for tau_m (y), 1-D samples.

    corr: Pearson correlation; slope, intercept, r2_fit: least squares tau_m ~ k tau_e + b and
    its R^2 (= corr^2); r2_identity: 1 - sum (tau_m - tau_e)^2 / sum (tau_m - mean)^2, the claim
    tau_e = tau_m taken literally (can be negative). None where undefined (constant samples)."""
    x, y = np.asarray(tau_e, np.float64), np.asarray(tau_m, np.float64)
    out = dict(n=int(x.size), corr=_corr(x, y), slope=None, intercept=None, r2_fit=None, r2_identity=None)
    if out["corr"] is not None:
        k, b = np.polyfit(x, y, 1)
        out.update(slope=float(k), intercept=float(b), r2_fit=out["corr"] ** 2)
    sst = float(((y - y.mean()) ** 2).sum()) if y.size else 0.0
    if y.size >= 3 and sst > 1e-12:
        out["r2_identity"] = 1.0 - float(((y - x) ** 2).sum()) / sst
    return out


def fit_gain(phi, dtau) -> dict:
    """Least squares through the origin dtau ~ K_u phi (Eq. 7, one joint), 1-D samples.

    k_u = sum phi dtau / sum phi^2; r2 = 1 - sum (dtau - k_u phi)^2 / sum dtau^2 (uncentered: the
    model has no offset, so this is the fraction of dtau's energy explained; for a constant dtau
    it is mean(phi)^2 / mean(phi^2), 1 only if phi is constant too); corr: Pearson correlation of
    phi and dtau (None for a constant dtau)."""
    x, y = np.asarray(phi, np.float64), np.asarray(dtau, np.float64)
    out = dict(n=int(x.size), k_u=None, r2=None, corr=_corr(x, y))
    sxx, syy = float((x * x).sum()), float((y * y).sum())
    if x.size >= 3 and sxx > 1e-12:
        k = float((x * y).sum()) / sxx
        out["k_u"] = k
        if syy > 1e-12:
            out["r2"] = 1.0 - float(((y - k * x) ** 2).sum()) / syy
    return out


def joint_stats(rec, robots, t0, name, mode="original") -> list[dict]:
    """Per (phase, joint) rows: tracking gap |a - q|, RMS tau_e / tau_m and their agreement.

    Phases: "stance", "stance_after_touchdown" (stance without each run's touch-down sample, whose
    contact force can be the landing impact) and "swing"."""
    r = lambda x: x[:, robots]  # noqa: E731
    a, q, tau_m, bias = r(rec.a), r(rec.q), r(rec.tau_m), r(rec.bias)
    tau_e = r(rec.kp)[..., None] * (a - q)
    stance = stance_mask(r(rec.contact))
    touchdown = np.repeat(touchdown_mask(r(rec.contact)), 3, axis=-1)
    valid = _valid(rec, robots, t0)[..., None]
    masks = dict(stance=stance, stance_after_touchdown=stance & ~touchdown, swing=~stance)
    rows = []
    for phase in PHASES:
        mask = valid & masks[phase]
        for j, joint in enumerate(JOINTS):
            m = mask[..., j]
            te, tm, gap = tau_e[..., j][m], tau_m[..., j][m], np.abs(a - q)[..., j][m]
            ag = agreement(te, tm)
            with_bias = agreement(te, tm + bias[..., j][m])["r2_identity"]
            rms = lambda x: float(np.sqrt(np.mean(x ** 2))) if x.size else None  # noqa: E731
            rows.append(dict(condition=name, mode=mode, phase=phase, joint=joint,
                             gap_mean=float(gap.mean()) if gap.size else None, gap_max=float(gap.max()) if gap.size else None,
                             tau_e_rms=rms(te), tau_m_rms=rms(tm), **ag, r2_identity_with_bias=with_bias))
    return rows


def _phase_bin(phase):
    return np.where(np.isfinite(phase), np.minimum((np.nan_to_num(phase) * PHASE_BINS).astype(int), PHASE_BINS - 1), -1)


def nominal_profile(rec, robots, t0):
    """Nominal stance contact torque per joint: (bin means [PHASE_BINS, 12], overall mean [12]).
    A bin with no samples gets the overall mean; a joint never in stance gets 0."""
    valid = _valid(rec, robots, t0)
    contact = rec.contact[:, robots]
    bins = np.repeat(_phase_bin(stance_phase(contact)), 3, axis=-1)  # [T, R, 12]
    stance = stance_mask(contact) & valid[..., None]
    tau_m = rec.tau_m[:, robots]
    overall = np.array([tau_m[..., j][stance[..., j]].mean() if stance[..., j].any() else 0.0 for j in range(12)])
    prof = np.tile(overall, (PHASE_BINS, 1))
    for b in range(PHASE_BINS):
        for j in range(12):
            m = stance[..., j] & (bins[..., j] == b)
            if m.any():
                prof[b, j] = tau_m[..., j][m].mean()
    return prof, overall


def demanded_torque(rec, robots, dist: D.Disturbance, profile) -> np.ndarray:
    """Delta_tau [T, R, 12] the disturbance demands of the motors (module doc)."""
    prof, overall = profile
    tau_d = np.asarray(dist.joint_torque, np.float64)
    dtau = np.broadcast_to(-tau_d, rec.tau_m[:, robots].shape).copy()
    if float(dist.payload_mass) != 0.0:
        bins = np.repeat(_phase_bin(stance_phase(rec.contact[:, robots])), 3, axis=-1)
        j = np.broadcast_to(np.arange(12), bins.shape)
        ref = np.where(bins >= 0, prof[np.maximum(bins, 0), j], overall[j])
        dtau += rec.tau_m[:, robots] - ref
    return dtau


def eq7_rows(rec, gidx, gs, t0) -> list[dict]:
    """Per disturbance and joint: K_u fits on baseline and proposed stance samples, RL2AC's K_hat."""
    ref = [i for i, g in enumerate(gs) if g.mode == "original" and tuple(g.command) == tuple(EQ7_COMMAND)]
    if not ref:
        raise ValueError(f"no nominal group at {EQ7_COMMAND} for Eq. (7)")
    profile = nominal_profile(rec, np.flatnonzero(gidx == ref[0]), t0)
    T = rec.alive.shape[0]
    late = max(t0, T - max(1, T // 4))  # the last quarter: what K_hat converges to
    out = []
    for name in dict.fromkeys(g.name for g in gs if g.part == "eq7"):
        row = {}
        for mode in ("baseline", "proposed"):
            gi = [i for i, g in enumerate(gs) if g.name == name and g.mode == mode]
            if not gi:
                continue
            g, robots = gs[gi[0]], np.flatnonzero(gidx == gi[0])
            dtau = demanded_torque(rec, robots, g.disturbance, profile)
            phi = rec.a[:, robots] - rec.q_ref[:, robots]
            mask = stance_mask(rec.contact[:, robots]) & _valid(rec, robots, t0)[..., None]
            for j in range(12):
                m = mask[..., j]
                fit = fit_gain(phi[..., j][m], dtau[..., j][m])
                r = row.setdefault(j, dict(disturbance=name, joint=JOINTS[j]))
                r[f"dtau_mean_{mode}"] = float(dtau[..., j][m].mean()) if m.any() else None
                r.update({f"{k}_{mode}": v for k, v in fit.items()})
                if mode == "proposed":
                    lm = _valid(rec, robots, t0)  # K_hat adapts in stance and holds in swing
                    lm[:late] = False
                    r["k_hat_final"] = float(rec.k_hat[:, robots, j][lm].mean()) if lm.any() else None
                    tc, dt_ = rec.tau_comp[:, robots, j][m], dtau[..., j][m]
                    r["corr_compensation"] = _corr(tc, dt_)  # shape of RL2AC's K_hat phi against dtau
                    syy = float((dt_ ** 2).sum())
                    r["r2_compensation_identity"] = (1.0 - float(((dt_ - tc) ** 2).sum()) / syy) if syy > 1e-12 else None
        out += [row[j] for j in sorted(row)]
    return out


def group_summary(rec, robots, t0, dt, g: Group) -> dict:
    alive = rec.alive[:, robots]
    v = metrics.mean_velocity(rec.vx[:, robots], alive, dt, t0 * dt)
    w = metrics.mean_velocity(rec.w_z[:, robots], alive, dt, t0 * dt)
    duty = stance_mask(rec.contact[:, robots])[..., ::3] & _valid(rec, robots, t0)[..., None]
    n = _valid(rec, robots, t0).sum()
    return dict(condition=g.name, mode=g.mode, part=g.part, command=list(g.command), num_robots=int(robots.size),
                mean_vx=float(v.mean()), mean_yaw_rate=float(w.mean()), fall_rate=float(metrics.fell(alive).mean()),
                duty_factor=(duty.sum((0, 1)) / max(int(n), 1)).tolist(),
                gait_frequency=metrics.gait_frequency(rec.contact[t0:, robots], dt).mean(0).tolist(),
                settings=g.settings if g.mode == "proposed" else None)


def pooled_stats(rec, gidx, gs, t0) -> list[dict]:
    """joint_stats over all Part A robots together ("all_commands")."""
    robots = np.flatnonzero(np.isin(gidx, [i for i, g in enumerate(gs) if g.part == "commands"]))
    return joint_stats(rec, robots, t0, "all_commands")


# ---- figures -------------------------------------------------------------------------------------


def _shade_stance(ax, t, on, color="0.85"):
    """Shade the spans where on [T] is 1 (one sample = one policy step, centred on its time)."""
    if t.size == 0:
        return
    dt = t[1] - t[0] if t.size > 1 else 0.02
    edges = np.diff(np.concatenate([[0], on.astype(int), [0]]))
    for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        ax.axvspan(t[s] - dt / 2, t[e - 1] + dt / 2, color=color, lw=0, zorder=0)


def gait_window(contact, t0, dt, seconds=1.0):
    """Sample range (s, e) of the last two full gait cycles of the FR foot (touch-down to
    touch-down) after t0, or the last `seconds` when there are fewer than three touch-downs."""
    on = np.asarray(contact)[:, 0] > 0.5
    td = np.flatnonzero(~on[:-1] & on[1:]) + 1
    td = td[td >= t0]
    if td.size >= 3:
        return int(td[-3]), int(td[-1]) + 1
    T = on.shape[0]
    return max(t0, T - int(round(seconds / dt))), T


def figure_a_vs_q(rec, robot, t0, dt, path, title):
    """Fig. 2: a and q of every joint over two gait cycles, stance shaded."""
    plt = plots.plt
    s, e = gait_window(rec.contact[:, robot], t0, dt)
    t = np.arange(s, e) * dt
    fig, axes = plt.subplots(4, 3, figsize=(10, 7), sharex=True, squeeze=False, layout="constrained")
    for j in range(12):
        ax = axes[j // 3, j % 3]
        _shade_stance(ax, t, rec.contact[s:e, robot, j // 3] > 0.5)
        ax.plot(t, rec.a[s:e, robot, j], "--", color="tab:red", lw=1.0, label="a (action)")
        ax.plot(t, rec.q[s:e, robot, j], color="tab:blue", lw=1.0, label="q")
        ax.plot(t, rec.q_ref[s:e, robot, j], ":", color="tab:green", lw=0.9, label="q_r")
        ax.set_title(plots.JOINTS[j], fontsize=8)
    axes[0, 0].legend(fontsize=6)
    for ax in axes[-1]:
        ax.set_xlabel("t (s); grey = stance")
    fig.suptitle(title, fontsize=9)
    io.save_figure(fig, path)
    plt.close(fig)


def _norm(x):
    m = np.max(np.abs(x)) if x.size else 0.0
    return x / m if m > 0 else x


def figure_tau(rec, robot, t0, dt, path, title):
    """Fig. 3: normalized tau_e and tau_m (x / max|x| over the window) per joint, stance shaded."""
    plt = plots.plt
    s, e = gait_window(rec.contact[:, robot], t0, dt, seconds=1.5)
    t = np.arange(s, e) * dt
    tau_e = rec.kp[s:e, robot, None] * (rec.a[s:e, robot] - rec.q[s:e, robot])
    fig, axes = plt.subplots(4, 3, figsize=(10, 7), sharex=True, squeeze=False, layout="constrained")
    for j in range(12):
        ax = axes[j // 3, j % 3]
        _shade_stance(ax, t, rec.contact[s:e, robot, j // 3] > 0.5)
        ax.plot(t, _norm(tau_e[:, j]), color="tab:red", lw=1.0, label="norm(τ_e)")
        ax.plot(t, _norm(rec.tau_m[s:e, robot, j]), color="k", lw=1.0, label="norm(τ_m)")
        ax.set_title(plots.JOINTS[j], fontsize=8)
        ax.set_ylim(-1.1, 1.1)
    axes[0, 0].legend(fontsize=6)
    for ax in axes[-1]:
        ax.set_xlabel("t (s); grey = stance")
    fig.suptitle(title, fontsize=9)
    io.save_figure(fig, path)
    plt.close(fig)


def figure_scatter(rec, gidx, gs, t0, path, title, max_points=3000):
    """tau_m against tau_e (Nm) over stance samples, per joint, one colour per command; y = x."""
    plt = plots.plt
    fig, axes = plt.subplots(4, 3, figsize=(10, 9), squeeze=False, layout="constrained")
    rng = np.random.default_rng(0)
    for gi, g in enumerate(gs):
        if g.part != "commands":
            continue
        robots = np.flatnonzero(gidx == gi)
        tau_e = rec.kp[:, robots, None] * (rec.a[:, robots] - rec.q[:, robots])
        mask = stance_mask(rec.contact[:, robots]) & _valid(rec, robots, t0)[..., None]
        for j in range(12):
            x, y = tau_e[..., j][mask[..., j]], rec.tau_m[:, robots, j][mask[..., j]]
            if x.size > max_points:
                k = rng.choice(x.size, max_points, replace=False)
                x, y = x[k], y[k]
            axes[j // 3, j % 3].scatter(x, y, s=2, alpha=0.4, label=g.name)
    for j in range(12):
        ax = axes[j // 3, j % 3]
        lo, hi = ax.get_xlim()
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.7)
        ax.set_title(plots.JOINTS[j], fontsize=8)
    axes[0, 0].legend(fontsize=6, markerscale=4)
    axes[-1, 1].set_xlabel("τ_e = Kp (a - q) (Nm), stance")
    axes[1, 0].set_ylabel("τ_m = -JᵀF (Nm)")
    fig.suptitle(title, fontsize=9)
    io.save_figure(fig, path)
    plt.close(fig)


def figure_eq7(rows, path, title):
    """K_u fitted on baseline / proposed stance samples and RL2AC's K_hat, per joint and disturbance."""
    plt = plots.plt
    names = list(dict.fromkeys(r["disturbance"] for r in rows))
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.4 * len(names) + 0.4), squeeze=False, layout="constrained")
    x = np.arange(12)
    val = lambda v: np.nan if v is None else v  # noqa: E731
    for ax, name in zip(axes[:, 0], names):
        rs = [r for r in rows if r["disturbance"] == name]
        for off, key, col, lab in ((-0.27, "k_u_baseline", "tab:red", "K_u fit (baseline, PD)"),
                                   (0.0, "k_u_proposed", "tab:blue", "K_u fit (proposed)"),
                                   (0.27, "k_hat_final", "k", "K̂ (RL2AC, last quarter)")):
            ax.bar(x + off, [val(r.get(key)) for r in rs], width=0.27, color=col, label=lab)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xticks(x, plots.JOINTS, fontsize=7)
        ax.set_title(name, fontsize=8)
        ax.set_ylabel("Nm/rad")
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(title, fontsize=9)
    io.save_figure(fig, path)
    plt.close(fig)


# ---- the experiment ------------------------------------------------------------------------------


def _f(x, d=2):
    return "—" if x is None else f"{x:.{d}f}"


def _markdown(payload) -> list[str]:
    s = payload["settings"]
    untrained = "untrained" in s["policy"]
    md = [f"# {NAME}: what the PD error encodes (Section IV, Fig. 2-3) and Eq. (7)", "",
          f"Policy: **{s['policy']}**. {s['num_robots']} robots per group, {s['seconds']:g} s each "
          f"(first {s['warmup_s']:g} s left out), seed {s['seed']}, RL2AC variant {s['variant']}, flat ground.", ""]
    if untrained:
        md += ["**The untrained policy does not walk: these numbers exercise the pipeline and say nothing "
               "about the paper's claims.**", ""]
    md += [f"Paper: {payload['paper']}", "",
           "τ_e = Kp (a − q); τ_m = −Σ_c J_cᵀ f_c (f_c: ground force on the foot, J_c: Jacobian of the "
           "contact point w.r.t. the leg's joints): the joint torque that holds the contact force, so that "
           "in static stance τ_e ≈ τ_m + gravity of the leg. Stance = the foot's contact flag.", "",
           "## Groups", "", "| group | mode | command | robots | mean v_x | mean yaw rate | fall rate | duty factor FR/FL/RR/RL |",
           "|---|---|---|---|---|---|---|---|"]
    for r in payload["rows"]:
        md.append(f"| {r['condition']} | {r['mode']} | {', '.join(f'{x:g}' for x in r['command'])} | {r['num_robots']} "
                  f"| {r['mean_vx']:.3f} | {r['mean_yaw_rate']:.3f} | {r['fall_rate']:.2f} "
                  f"| {' / '.join(f'{x:.2f}' for x in r['duty_factor'])} |")
    md += ["", "## τ_e vs τ_m per joint, all commands pooled (PD, no disturbance)", "",
           "gap = mean |a − q| (rad); r = corr(τ_e, τ_m); k, R² = slope and R² of τ_m ≈ k τ_e + b; "
           "R²_id = 1 − Σ(τ_m − τ_e)²/Σ(τ_m − mean)² (τ_e = τ_m literally); R²_id+G: the same against τ_m + "
           "the leg's gravity/Coriolis. In swing τ_m = 0 by construction.", "",
           "r w/o TD: r in stance without the touch-down samples (which can catch landing impacts).", "",
           "| joint | gap stance | gap swing | RMS τ_e stance / swing (Nm) | RMS τ_m stance | r stance | k stance "
           "| R² stance | R²_id stance | R²_id+G stance | r w/o TD | stance samples |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    pooled = {(r["phase"], r["joint"]): r for r in payload["pooled"]}
    for j in JOINTS:
        st, sw, late = pooled[("stance", j)], pooled[("swing", j)], pooled[("stance_after_touchdown", j)]
        md.append(f"| {j} | {_f(st['gap_mean'], 3)} | {_f(sw['gap_mean'], 3)} | {_f(st['tau_e_rms'])} / {_f(sw['tau_e_rms'])} "
                  f"| {_f(st['tau_m_rms'])} | {_f(st['corr'])} | {_f(st['slope'])} | {_f(st['r2_fit'])} "
                  f"| {_f(st['r2_identity'])} | {_f(st['r2_identity_with_bias'])} | {_f(late['corr'])} | {st['n']} |")
    md += ["", "Per command, stance, mean over the 12 joints (per-joint rows in results.json `per_joint`):", "",
           "| command | gap stance | gap swing | r stance | R² stance | R²_id stance |", "|---|---|---|---|---|---|"]
    mean = lambda xs: None if not [x for x in xs if x is not None] else float(np.mean([x for x in xs if x is not None]))  # noqa: E731
    for name, _ in COMMANDS:
        rs = [r for r in payload["per_joint"] if r["condition"] == name]
        st = [r for r in rs if r["phase"] == "stance"]
        sw = [r for r in rs if r["phase"] == "swing"]
        md.append(f"| {name} | {_f(mean([r['gap_mean'] for r in st]), 3)} | {_f(mean([r['gap_mean'] for r in sw]), 3)} "
                  f"| {_f(mean([r['corr'] for r in st]))} | {_f(mean([r['r2_fit'] for r in st]))} "
                  f"| {_f(mean([r['r2_identity'] for r in st]))} |")
    md += ["", "## Eq. (7): Δτ ≈ K_u (a − q_r) over stance samples", "",
           "Δτ: −τ_d for a joint-torque disturbance (exact); for a payload, τ_m minus the nominal robot's stance "
           "τ_m at the same stance phase. K_u: least squares through the origin; R² uncentered (share of ΣΔτ² "
           "explained). K̂: RL2AC's gain over the last quarter of the run; R²_comp: Δτ against RL2AC's own "
           "compensation K̂φ taken literally.", "",
           "| disturbance | joint | mean Δτ (Nm) | K_u baseline | R² baseline | r baseline | K_u proposed "
           "| R² proposed | K̂ final | R²_comp |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in payload["eq7"]:
        md.append(f"| {r['disturbance']} | {r['joint']} | {_f(r.get('dtau_mean_baseline'))} | {_f(r.get('k_u_baseline'))} "
                  f"| {_f(r.get('r2_baseline'))} | {_f(r.get('corr_baseline'))} | {_f(r.get('k_u_proposed'))} "
                  f"| {_f(r.get('r2_proposed'))} | {_f(r.get('k_hat_final'))} | {_f(r.get('r2_compensation_identity'))} |")
    md += ["", f"Wall time {s['wall_s']:.1f} s. Figures: fig2_a_vs_q.png, fig3_tau_<command>.png, "
           "fig3_scatter.png, eq7_gains.png; CSVs: per_joint.csv, eq7.csv, fig2_trace.csv."]
    return md


PAPER = ("qualitative only: in stance q does not track a while in swing it does (Fig. 2); normalized "
         "τ_e = Kp(a − q) 'can well approximate' normalized τ_m = JᵀF under every command (Fig. 3); "
         "Eq. (7) Δτ ≈ K_u(a − q_r) is assumed, not measured")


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
    rows = [group_summary(rec, np.flatnonzero(gidx == gi), t0, dt, g) for gi, g in enumerate(gs)]
    per_joint = []
    for gi, g in enumerate(gs):
        per_joint += joint_stats(rec, np.flatnonzero(gidx == gi), t0, g.name, g.mode)
    pooled = pooled_stats(rec, gidx, gs, t0)
    eq7 = eq7_rows(rec, gidx, gs, t0)

    ref = next(gi for gi, g in enumerate(gs) if g.name == REFERENCE)
    robot0 = int(np.flatnonzero(gidx == ref)[0])
    figure_a_vs_q(rec, robot0, t0, dt, out / "fig2_a_vs_q.png",
                  f"a vs q over two gait cycles, command {REFERENCE} (Fig. 2); policy: {policy_label}")
    for gi, g in enumerate(gs):
        if g.part == "commands":
            r0 = int(np.flatnonzero(gidx == gi)[0])
            figure_tau(rec, r0, t0, dt, out / f"fig3_tau_{g.name}.png",
                       f"normalized τ_e vs τ_m, command {g.name} {g.command} (Fig. 3); policy: {policy_label}")
    figure_scatter(rec, gidx, gs, t0, out / "fig3_scatter.png", f"τ_m vs τ_e in stance, all commands; policy: {policy_label}")
    figure_eq7(eq7, out / "eq7_gains.png", f"Eq. (7): fitted K_u vs RL2AC's K̂; policy: {policy_label}")

    keys = ["condition", "mode", "phase", "joint", "n", "gap_mean", "tau_e_rms", "tau_m_rms", "corr", "slope",
            "intercept", "r2_fit", "r2_identity", "r2_identity_with_bias"]
    io.write_csv(out / "per_joint.csv", keys, [[r[k] for k in keys] for r in pooled + per_joint])
    ekeys = list(eq7[0]) if eq7 else []
    io.write_csv(out / "eq7.csv", ekeys, [[r.get(k) for k in ekeys] for r in eq7])
    s, e = gait_window(rec.contact[:, robot0], t0, dt)
    tau_e0 = rec.kp[s:e, robot0, None] * (rec.a[s:e, robot0] - rec.q[s:e, robot0])
    trace = np.column_stack([np.arange(s, e) * dt, rec.contact[s:e, robot0], rec.a[s:e, robot0], rec.q[s:e, robot0],
                             rec.q_ref[s:e, robot0], tau_e0, rec.tau_m[s:e, robot0]])
    header = (["t"] + [f"contact_{leg}" for leg in c.LEG_NAMES] + [f"a_{j}" for j in JOINTS] + [f"q_{j}" for j in JOINTS]
              + [f"q_r_{j}" for j in JOINTS] + [f"tau_e_{j}" for j in JOINTS] + [f"tau_m_{j}" for j in JOINTS])
    io.write_csv(out / "fig2_trace.csv", header, trace.round(5).tolist())

    settings = dict(seconds=seconds, warmup_s=warmup, num_robots=num_robots, seed=seed, variant=variant,
                    policy=policy_label, terrain="flat", sample_rate_hz=1.0 / dt, wall_s=round(time.perf_counter() - t_start, 2),
                    simulate_s=round(sim_s, 2), commands={n: list(cm) for n, cm in COMMANDS}, phase_bins=PHASE_BINS)
    method = dict(
        tau_e="Kp (a - q), Kp = 20 (nominal actuator), sampled after each 50 Hz policy step",
        tau_m="-sum_c J_c^T f_c: f_c ground force on the foot (mjx support.contact_force), J_c translational "
              "Jacobian of the contact point on the foot body w.r.t. qvel[6:18] (mjx support.jac); the joint "
              "torque that holds the contact force (static stance: Kp(a-q) - Kd qd = tau_m + qfrc_bias)",
        stance="foot contact flag (contact distance < 1 mm, envs.a1.model.foot_contact)",
        dtau="joint torque disturbance: -tau_d; payload: tau_m - nominal tau_m at the same stance phase",
        k_u_fit="least squares through the origin per joint over stance samples; r2 uncentered",
        k_hat_final="mean K_hat (diagonal) over the last quarter of the run, stance samples of alive robots",
    )
    payload = dict(experiment=NAME, paper=PAPER, settings=settings, method=method, joints=JOINTS, rows=rows,
                   pooled=pooled, per_joint=per_joint, eq7=eq7)
    io.write_json(out / "results.json", payload)
    io.write_text(out / "table.md", "\n".join(_markdown(payload)) + "\n")
    return payload


def run(args) -> dict:
    """The `python -m eval --experiment mechanism` runner (Experiment.run)."""
    from eval import policies
    from rl2ac_jax.checkpoint_io import CheckpointError

    try:
        policy, label = policies.resolve(args.checkpoint)
    except (CheckpointError, FileNotFoundError, ValueError) as e:
        print(f"error: {str(e).splitlines()[0] if str(e) else type(e).__name__} "
              "(pass --checkpoint PATH, or --checkpoint untrained for a smoke run)", file=sys.stderr)
        raise SystemExit(2)
    seconds = args.seconds if args.seconds is not None else DEFAULT_SECONDS
    num_robots = args.num_robots or 8
    out = Path(args.out) / NAME
    payload = run_mechanism(policy, label, out, num_robots=num_robots, seconds=seconds, seed=args.seed,
                            variant=args.variant)
    pooled = {(r["phase"], r["joint"]): r for r in payload["pooled"]}
    print(f"mechanism ({label}): stance corr(τ_e, τ_m) per joint: "
          + ", ".join(f"{j} {_f(pooled[('stance', j)]['corr'])}" for j in JOINTS))
    print(f"wrote {out}/ (results.json, table.md, CSVs, PNGs) in {payload['settings']['wall_s']:.1f} s")
    return payload
