"""Section IV's statistics on the mechanism study's records (numpy): what a - q encodes, and Eq. (7).

Inputs are eval/mechanism.py's MechRecord arrays [T, B, ...] (one sample per 50 Hz policy step),
a robot selection and t0, the first sample counted (after the warm-up). Conventions, per joint
(joint order FR, FL, RR, RL x hip, thigh, calf):

- tau_e = Kp (a - q), the P part of the PD torque (Eq. 2); tau_m = - sum_c J_c^T f_c, the contact
  torque (envs/a1/contact.py).
- Stance / swing: a joint is in stance when its foot's contact flag is 1 (model.foot_contact:
  contact distance < 1 mm, the flag the RL2AC controller gates on); swing otherwise. In swing
  tau_m = 0 by construction, so correlations there are undefined (None). A sample at a
  touch-down can catch the landing impact that the 50 Hz PD error cannot follow;
  "stance_after_touchdown" repeats the stance statistics without each stance run's first sample.
- Samples after a robot's fall and before t0 are left out.
- Delta_tau of Eq. (7): the extra joint torque the disturbance demands of the motors (so that the
  ideal compensation is K_hat phi = Delta_tau; controller.py: tau = K_hat^T phi + PD):
  * a joint torque disturbance tau_d (qfrc_applied, the RF-leg torque): Delta_tau = - tau_d,
    known exactly (the motors must cancel it);
  * a payload: the joint rows of a leg's dynamics do not contain the trunk, so the load reaches
    the joints only through the contact forces: Delta_tau = tau_m - tau_m_nominal(phase), the
    contact torque of the disturbed robot minus the nominal robot's (same command, PD, no
    disturbance) mean contact torque at the same stance phase (fraction of the stance interval
    elapsed, PHASE_BINS bins; samples of stance intervals cut by the window's ends, or bins the
    nominal robots never visit, use the nominal mean over all stance samples).
  A disturbance with both parts gets the sum.
- The Eq. (7) fit: per joint, over stance samples, least squares through the origin
  Delta_tau ~ K_u (a - q_r), with its uncentered R^2 and the correlation; RL2AC's K_hat over the
  last quarter of the run beside it.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from envs.a1 import constants
from envs.a1 import disturbance as disturbance_lib
from eval import metrics

PHASE_BINS = 5  # stance-phase bins for the payload's matched nominal contact torque
JOINTS = [f"{leg}_{j}" for leg in constants.LEG_NAMES for j in ("hip", "thigh", "calf")]
PHASES = ("stance", "stance_after_touchdown", "swing")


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


def valid_mask(rec, robots, t0) -> np.ndarray:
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
    valid = valid_mask(rec, robots, t0)[..., None]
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
    valid = valid_mask(rec, robots, t0)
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


def demanded_torque(rec, robots, dist: disturbance_lib.Disturbance, profile) -> np.ndarray:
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


def eq7_rows(rec, gidx, gs, t0, nominal_command) -> list[dict]:
    """Per disturbance and joint: K_u fits on baseline and proposed stance samples, RL2AC's K_hat.

    gs: the groups (name, mode, command, disturbance, part) of the robots, gidx [B] each robot's
    group; the payload's Delta_tau is matched against the "original" group at nominal_command."""
    ref = [i for i, g in enumerate(gs) if g.mode == "original" and tuple(g.command) == tuple(nominal_command)]
    if not ref:
        raise ValueError(f"no nominal group at {tuple(nominal_command)} for Eq. (7)")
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
            mask = stance_mask(rec.contact[:, robots]) & valid_mask(rec, robots, t0)[..., None]
            for j in range(12):
                m = mask[..., j]
                fit = fit_gain(phi[..., j][m], dtau[..., j][m])
                r = row.setdefault(j, dict(disturbance=name, joint=JOINTS[j]))
                r[f"dtau_mean_{mode}"] = float(dtau[..., j][m].mean()) if m.any() else None
                r.update({f"{k}_{mode}": v for k, v in fit.items()})
                if mode == "proposed":
                    lm = valid_mask(rec, robots, t0)  # K_hat adapts in stance and holds in swing
                    lm[:late] = False
                    r["k_hat_final"] = float(rec.k_hat[:, robots, j][lm].mean()) if lm.any() else None
                    tc, dt_ = rec.tau_comp[:, robots, j][m], dtau[..., j][m]
                    r["corr_compensation"] = _corr(tc, dt_)  # shape of RL2AC's K_hat phi against dtau
                    syy = float((dt_ ** 2).sum())
                    r["r2_compensation_identity"] = (1.0 - float(((dt_ - tc) ** 2).sum()) / syy) if syy > 1e-12 else None
        out += [row[j] for j in sorted(row)]
    return out


def group_summary(rec, robots, t0, dt, g) -> dict:
    """One results.json row of a group g (name, mode, part, command, settings): speed, falls, gait."""
    alive = rec.alive[:, robots]
    v = metrics.mean_velocity(rec.vx[:, robots], alive, dt, t0 * dt)
    w = metrics.mean_velocity(rec.w_z[:, robots], alive, dt, t0 * dt)
    duty = stance_mask(rec.contact[:, robots])[..., ::3] & valid_mask(rec, robots, t0)[..., None]
    n = valid_mask(rec, robots, t0).sum()
    return dict(condition=g.name, mode=g.mode, part=g.part, command=list(g.command), num_robots=int(robots.size),
                mean_vx=float(v.mean()), mean_yaw_rate=float(w.mean()), fall_rate=float(metrics.fell(alive).mean()),
                duty_factor=(duty.sum((0, 1)) / max(int(n), 1)).tolist(),
                gait_frequency=metrics.gait_frequency(rec.contact[t0:, robots], dt).mean(0).tolist(),
                settings=g.settings if g.mode == "proposed" else None)


def pooled_stats(rec, gidx, gs, t0) -> list[dict]:
    """joint_stats over all Part A robots together ("all_commands")."""
    robots = np.flatnonzero(np.isin(gidx, [i for i, g in enumerate(gs) if g.part == "commands"]))
    return joint_stats(rec, robots, t0, "all_commands")
