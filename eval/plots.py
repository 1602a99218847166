"""Figures mirroring the paper's (matplotlib, Agg backend, written atomically)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from envs.a1 import constants  # noqa: E402
from eval import io  # noqa: E402

COLORS = {"original": "tab:green", "baseline": "tab:red", "proposed": "tab:blue", "no_composite": "tab:cyan",
          "no_forgetting": "tab:purple", "ungated": "tab:olive", "full": "tab:gray", "integral": "tab:orange",
          "dob": "tab:brown", "integral_now": "gold", "dob_now": "sienna", "proposed (robust)": "tab:pink"}  # every mode of eval/sweeps.py MODE_SPECS,
# and the compensators report's leaky RL2AC row
JOINTS = [f"{leg} {j}" for leg in constants.LEG_NAMES for j in ("hip", "thigh", "calf")]


def velocity_vs_time(groups, dt, path, title, command=None):
    """Forward velocity over time per group (Fig. 6b, 11b, 19): the mean and the 2.5-97.5% band over
    every robot of the group, fallen or not (a fallen robot's v_x as simulated; the tables instead
    count it as 0 m/s from its fall on). Each line has its own colour: a mode's colour for its
    first group, then colours no mode uses."""
    fig, ax = plt.subplots(figsize=(7, 3.4))
    spare = iter(("black", "magenta", "teal", "navy", "darkred", "lime", "darkviolet", "darkkhaki"))
    used = set()
    for g in groups:
        t = np.arange(g.mean_trace["vx"].shape[0]) * dt
        col = COLORS.get(g.mode, "tab:gray")
        if col in used:
            col = next(spare, "k")
        used.add(col)
        ax.plot(t, g.mean_trace["vx"], color=col, label=f"{g.mode} ({g.condition.name}), mean of all robots")
        ax.fill_between(t, g.mean_trace["vx_lo"], g.mean_trace["vx_hi"], color=col, alpha=0.15)
    if command is not None:
        ax.axhline(command, color="k", ls="--", lw=0.8, label="command")
    ax.set(xlabel="t (s)", ylabel="v_x (m/s), all robots, fallen or not", title=title)
    ax.legend(fontsize=7)
    io.save_figure(fig, path)
    plt.close(fig)


def series(rows, xlabel, path, title, metric="mean_vx", ylabel="mean v_x (m/s)", reference=None):
    """A metric against the condition's value, per mode, with 95% CI (Fig. 10, 21)."""
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for mode in [m for m in COLORS if m != "original" and any(r["mode"] == m for r in rows)]:
        rs = sorted((r for r in rows if r["mode"] == mode and r["value"] is not None), key=lambda r: r["value"])
        if not rs:
            continue
        x = [r["value"] for r in rs]
        y = [r[metric] for r in rs]
        ax.plot(x, y, "o-", color=COLORS[mode], label=mode, ms=3)
        key = "vx_ci95" if metric == "mean_vx" else f"{metric}_ci95"
        if all(key in r for r in rs):
            ax.fill_between(x, [r[key][0] for r in rs], [r[key][1] for r in rs], color=COLORS[mode], alpha=0.15)
    for r in rows:
        if r["mode"] == "original":
            ax.axhline(r[metric], color=COLORS["original"], ls=":", label=f"original ({r['condition']})")
            break
    if reference is not None:
        ax.plot(*reference, "k--", lw=0.8, label="command")
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.legend(fontsize=7)
    io.save_figure(fig, path)
    plt.close(fig)


def joint_traces(groups, key, dt, path, title, ylabel, joints=range(12)):
    """Per-joint traces (mean over robots) of K_hat (Fig. 8, 14, 16) or q - q_r (Fig. 17)."""
    joints = list(joints)
    fig, axes = plt.subplots(len(joints) // 3, 3, figsize=(10, 1.6 * len(joints) // 3 + 0.6), sharex=True, squeeze=False)
    for g in groups:
        t = np.arange(g.mean_trace[key].shape[0]) * dt
        for i, j in enumerate(joints):
            axes[i // 3, i % 3].plot(t, g.mean_trace[key][:, j], color=COLORS[g.mode], lw=0.9, label=g.mode)
            axes[i // 3, i % 3].set_title(JOINTS[j], fontsize=8)
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(title + f" ({ylabel})", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    io.save_figure(fig, path)
    plt.close(fig)


def gait_diagram(groups, dt, path, title, seconds=3.0):
    """Foot contacts of one robot per mode over the last `seconds` (Fig. 7)."""
    fig, axes = plt.subplots(len(groups), 1, figsize=(8, 1.3 * len(groups) + 0.4), squeeze=False)
    for ax, g in zip(axes[:, 0], groups):
        contact = g.sample["contact"]
        n = min(contact.shape[0], int(seconds / dt))
        ax.imshow(contact[-n:].T, aspect="auto", cmap="Greys", interpolation="nearest",
                  extent=[0, n * dt, 3.5, -0.5], vmin=0, vmax=1)
        ax.set_yticks(range(4), constants.LEG_NAMES, fontsize=7)
        ax.set_title(f"{g.mode} ({g.condition.name})", fontsize=8)
    axes[-1, 0].set_xlabel("t (s), last window; black = stance")
    fig.suptitle(title, fontsize=9)
    io.save_figure(fig, path)
    plt.close(fig)


def paths(groups, path, title):
    """Base paths in each robot's start frame (Fig. 15): mean and a few robots per mode."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for g in groups:
        p = g.path
        for r in range(min(p.shape[1], 8)):
            ax.plot(p[:, r, 0], p[:, r, 1], color=COLORS[g.mode], alpha=0.25, lw=0.7)
        ax.plot(p[:, :, 0].mean(1), p[:, :, 1].mean(1), color=COLORS[g.mode], lw=2, label=g.mode)
    ax.set(xlabel="x (m, start heading)", ylabel="y (m, left)", title=title)
    ax.axis("equal")
    ax.legend(fontsize=7)
    io.save_figure(fig, path)
    plt.close(fig)


def gravity_projection(groups, dt, path, title):
    """Projected gravity x, y over time (Fig. 12): the CoM tilt under the disturbance."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3))
    for g in groups:
        t = np.arange(g.mean_trace["gravity"].shape[0]) * dt
        for i, name in enumerate(("g_x (pitch)", "g_y (roll)")):
            axes[i].plot(t, g.mean_trace["gravity"][:, i], color=COLORS[g.mode], label=g.mode)
            axes[i].set(title=name, xlabel="t (s)")
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    io.save_figure(fig, path)
    plt.close(fig)


def heatmap(matrix, xlabels, ylabels, path, title, cbar="score"):
    fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(xlabels), 0.8 + 0.5 * len(ylabels)))
    im = ax.imshow(matrix, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(xlabels)), xlabels, fontsize=7)
    ax.set_yticks(range(len(ylabels)), ylabels, fontsize=7)
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            ax.text(j, i, f"{matrix[i, j]:.3f}", ha="center", va="center", fontsize=6, color="w")
    fig.colorbar(im, ax=ax, label=cbar)
    ax.set_title(title, fontsize=9)
    io.save_figure(fig, path)
    plt.close(fig)


def law_bars(rows, path, title):
    """Tracking error per law with its fall rate written on the bar (the compensators experiment)."""
    fig, ax = plt.subplots(figsize=(1.2 + 0.7 * max(len(rows), 1), 3.2))
    x = range(len(rows))
    ax.bar(x, [r["tracking_error"] for r in rows], color=[COLORS.get(r["mode"], "tab:gray") for r in rows])
    for i, r in enumerate(rows):
        ax.text(i, r["tracking_error"], f"fall {r['fall_rate']:.2f}", ha="center", va="bottom", fontsize=6)
    ax.set_xticks(list(x), [r["mode"] for r in rows], rotation=30, fontsize=7)
    ax.set(ylabel="tracking error (m/s)", title=title)
    io.save_figure(fig, path)
    plt.close(fig)
