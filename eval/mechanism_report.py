"""The mechanism study's figures and tables (eval/mechanism.py): Fig. 2-3 of Section IV, Eq. (7).

Fig. 2: a, q and q_r of every joint over two gait cycles, stance shaded. Fig. 3: normalized
tau_e = Kp (a - q) against normalized tau_m = -J^T F per joint, and tau_m against tau_e over all
stance samples. Eq. (7): the fitted K_u beside RL2AC's K_hat. table.md renders results.json;
the CSVs hold the same rows and the Fig. 2 trace.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from envs.a1 import constants
from eval import io, plots
from eval import mechanism_stats as stats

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
    _finish_joint_grid(fig, axes, title, path)


def _finish_joint_grid(fig, axes, title, path):
    """Legend, time axis labels and title of a 4 x 3 per-joint figure; written and closed."""
    axes[0, 0].legend(fontsize=6)
    for ax in axes[-1]:
        ax.set_xlabel("t (s); grey = stance")
    fig.suptitle(title, fontsize=9)
    io.save_figure(fig, path)
    plots.plt.close(fig)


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
    _finish_joint_grid(fig, axes, title, path)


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
        mask = stats.stance_mask(rec.contact[:, robots]) & stats.valid_mask(rec, robots, t0)[..., None]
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


# ---- table.md ------------------------------------------------------------------------------------


def fmt(x, d=2):
    """A number with d decimals, "—" for None (undefined statistics)."""
    return "—" if x is None else f"{x:.{d}f}"


def markdown(payload, commands) -> list[str]:
    """table.md (lines) of a results.json payload; commands: the Part A command names, in order."""
    s = payload["settings"]
    untrained = "untrained" in s["policy"]
    md = [f"# {payload['experiment']}: what the PD error encodes (Section IV, Fig. 2-3) and Eq. (7)", "",
          f"Policy: **{s['policy']}**. {s['num_robots']} robots per group, {s['seconds']:g} s each "
          f"(first {s['warmup_s']:g} s left out), seed {s['seed']}, RL2AC variant {s['variant']}, flat ground"
          + (f", on {io.device_label(s['device'])}." if "device" in s else "."), ""]
    if s.get("paired"):
        md += ["Robots are paired: robot i of every group is the same robot (the same start and noise draws), "
               "so a difference between groups, robot against robot, is a paired difference.", ""]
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
    for j in stats.JOINTS:
        st, sw, late = pooled[("stance", j)], pooled[("swing", j)], pooled[("stance_after_touchdown", j)]
        md.append(f"| {j} | {fmt(st['gap_mean'], 3)} | {fmt(sw['gap_mean'], 3)} | {fmt(st['tau_e_rms'])} / {fmt(sw['tau_e_rms'])} "
                  f"| {fmt(st['tau_m_rms'])} | {fmt(st['corr'])} | {fmt(st['slope'])} | {fmt(st['r2_fit'])} "
                  f"| {fmt(st['r2_identity'])} | {fmt(st['r2_identity_with_bias'])} | {fmt(late['corr'])} | {st['n']} |")
    md += ["", "Per command, stance, mean over the 12 joints (per-joint rows in results.json `per_joint`):", "",
           "| command | gap stance | gap swing | r stance | R² stance | R²_id stance |", "|---|---|---|---|---|---|"]
    mean = lambda xs: None if not [x for x in xs if x is not None] else float(np.mean([x for x in xs if x is not None]))  # noqa: E731
    for name in commands:
        rs = [r for r in payload["per_joint"] if r["condition"] == name]
        st = [r for r in rs if r["phase"] == "stance"]
        sw = [r for r in rs if r["phase"] == "swing"]
        md.append(f"| {name} | {fmt(mean([r['gap_mean'] for r in st]), 3)} | {fmt(mean([r['gap_mean'] for r in sw]), 3)} "
                  f"| {fmt(mean([r['corr'] for r in st]))} | {fmt(mean([r['r2_fit'] for r in st]))} "
                  f"| {fmt(mean([r['r2_identity'] for r in st]))} |")
    md += ["", "## Eq. (7): Δτ ≈ K_u (a − q_r) over stance samples", "",
           "Δτ: −τ_d for a joint-torque disturbance (exact); for a payload, τ_m minus the nominal robot's stance "
           "τ_m at the same stance phase. K_u: least squares through the origin; R² uncentered (share of ΣΔτ² "
           "explained). K̂: RL2AC's gain over the last quarter of the run; R²_comp: Δτ against RL2AC's own "
           "compensation K̂φ taken literally.", "",
           "| disturbance | joint | mean Δτ (Nm) | K_u baseline | R² baseline | r baseline | K_u proposed "
           "| R² proposed | K̂ final | R²_comp |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in payload["eq7"]:
        md.append(f"| {r['disturbance']} | {r['joint']} | {fmt(r.get('dtau_mean_baseline'))} | {fmt(r.get('k_u_baseline'))} "
                  f"| {fmt(r.get('r2_baseline'))} | {fmt(r.get('corr_baseline'))} | {fmt(r.get('k_u_proposed'))} "
                  f"| {fmt(r.get('r2_proposed'))} | {fmt(r.get('k_hat_final'))} | {fmt(r.get('r2_compensation_identity'))} |")
    md += ["", f"Wall time {s['wall_s']:.1f} s. Figures: fig2_a_vs_q.png, fig3_tau_<command>.png, "
           "fig3_scatter.png, eq7_gains.png; CSVs: per_joint.csv, eq7.csv, fig2_trace.csv."]
    return md


# ---- files ---------------------------------------------------------------------------------------

PER_JOINT_KEYS = ["condition", "mode", "phase", "joint", "n", "gap_mean", "tau_e_rms", "tau_m_rms", "corr", "slope",
                  "intercept", "r2_fit", "r2_identity", "r2_identity_with_bias"]


def write_csvs(out: Path, payload, rec, robot, t0, dt) -> None:
    """per_joint.csv, eq7.csv and fig2_trace.csv (robot's a, q, q_r, tau_e, tau_m over its gait window)."""
    rows = payload["pooled"] + payload["per_joint"]
    io.write_csv(out / "per_joint.csv", PER_JOINT_KEYS, [[r[k] for k in PER_JOINT_KEYS] for r in rows])
    eq7 = payload["eq7"]
    ekeys = list(eq7[0]) if eq7 else []
    io.write_csv(out / "eq7.csv", ekeys, [[r.get(k) for k in ekeys] for r in eq7])
    s, e = gait_window(rec.contact[:, robot], t0, dt)
    tau_e = rec.kp[s:e, robot, None] * (rec.a[s:e, robot] - rec.q[s:e, robot])
    trace = np.column_stack([np.arange(s, e) * dt, rec.contact[s:e, robot], rec.a[s:e, robot], rec.q[s:e, robot],
                             rec.q_ref[s:e, robot], tau_e, rec.tau_m[s:e, robot]])
    J = stats.JOINTS
    header = (["t"] + [f"contact_{leg}" for leg in constants.LEG_NAMES] + [f"a_{j}" for j in J] + [f"q_{j}" for j in J]
              + [f"q_r_{j}" for j in J] + [f"tau_e_{j}" for j in J] + [f"tau_m_{j}" for j in J])
    io.write_csv(out / "fig2_trace.csv", header, trace.round(5).tolist())
