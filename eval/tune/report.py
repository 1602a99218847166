"""The tuning experiment's table and learning-curve plot."""

from __future__ import annotations

from typing import Sequence

from eval import io
from eval.tune import loss as tune_loss


def _devices(s: dict) -> str:
    """'Device: X' or, for a run resumed on another machine, which stage ran where."""
    here = io.device_label(s["device"]) if isinstance(s["device"], dict) else s["device"]
    stages = s.get("stage_devices") or {}
    if len(set(stages.values()) | {here}) <= 1:
        return f"Device: {here}"
    by = {}
    for stage, label in stages.items():
        by.setdefault(label, []).append(stage.replace("_", "-"))
    return "Devices: " + "; ".join(f"{', '.join(names)} on {label}" for label, names in by.items())


def report(payload: dict) -> list[str]:
    """table.md: the held-out comparison and what each way of tuning cost."""
    s = payload["settings"]
    lines = [f"# tune_{payload['disturbance']}: RL2AC settings by gradient vs grid vs paper", "",
             f"Condition: {payload.get('condition', payload['disturbance'])}. Policy: {s['policy']}. Tuned on "
             f"{s['num_robots']} robots x {s['steps']} steps of {s['seconds']:g} s "
             f"(gradient {_method(s)}, from the {s.get('start', 'paper')} settings, seed {s['seed']}, window "
             f"{s['window'] or 'none'}); held out: {s['num_robots']} robots, seed "
             f"{s['held_out_seed']}. {_devices(s)}."]
    sel = payload.get("selection")
    if sel is not None:  # older results.json files have no selection
        which = "the start" if sel["step"] == 0 else ("Adam's last" if sel["step"] == sel["of"] - 1
                                                      else f"after step {sel['step'] - 1}")
        if "lowest" in sel:  # since 2026-12-22: the lowest that beats the start beyond the robots' noise
            rule = (f"the lowest of its {sel['of']} iterates (the start, each step's) on {sel['num_robots']} fixed "
                    f"validation robots, seed {sel['seed']}, among those whose paired improvement over the start "
                    f"is significant (one-sided, family-wise {sel['alpha']:g}, z {sel['z']:.2f}); the start if none")
            lowest = ("" if sel["lowest"] == sel["step"] else
                      f"; the unguarded lowest was iterate {sel['lowest']}, not significantly below the start")
        else:
            rule = (f"the lowest of its {sel['of']} iterates (the start, each step's) on {sel['num_robots']} fixed "
                    f"validation robots, seed {sel['seed']}")
            lowest = ""
        lines += ["", f"tuned: Adam's last iterate; selected: {rule}: {which} (iterate {sel['step']}){lowest}."]
    lines += ["",
             "| settings | kappa | lambda0 | k0 | gamma0 | mean v_x (m/s) | 95% CI | fall rate | tracking error |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, row in payload["held_out"].items():
        st = row["settings"] or {}
        cell = lambda k: f"{st[k]:.3g}" if k in st else "—"  # noqa: E731
        lines.append(f"| {name} | {cell('kappa')} | {cell('lambda0')} | {cell('k0')} | {cell('gamma0')} | "
                     f"{row['mean_vx']:.3f} | [{row['vx_ci95'][0]:.3f}, {row['vx_ci95'][1]:.3f}] | "
                     f"{row['fall_rate']:.2f} | {row['tracking_error']:.3f} |")
    c = payload["cost_s"]
    secs = lambda x: "n/a (one call: compile only)" if x is None else f"{x:.1f} s"  # noqa: E731
    comp = payload.get("compile_s") or {}
    lines += ["", f"Cost on this device: gradient {secs(c['gradient'])} ({s['steps']} gradient steps), grid "
              f"{secs(c['grid'])} ({len(payload['grid'])} points in one batched program)"
              + (f", selection {secs(c['selection'])}" if c.get("selection") is not None else "")
              + f"; compile time excluded (gradient {secs(comp.get('gradient'))}, grid {secs(comp.get('grid'))}"
              + (f", selection {secs(comp['selection'])}" if comp.get("selection") is not None else "") + ")"
              + (f"; the held-out sweep {c['held_out']:.1f} s, compile included" if c.get("held_out") is not None else "")
              + f". Non-finite gradients skipped: {payload['skipped_steps']}."]
    return lines


def _method(s: dict) -> str:
    if s.get("method", "ad") == "ad":
        return "pathwise (reverse mode)"
    return f"smoothed, sigma {s['sigma']:g}, {s['pairs']} antithetic pairs"


def plot_curve(curve: list[dict], path, title: str, tuned: dict | None = None,
               validation: Sequence[float] | None = None, selected: int | None = None) -> None:
    """Loss, training v_x and the four settings per gradient step. Iterate i is the settings step i
    was taken at; the last one (`tuned`, after the last step) is drawn at x = len(curve), with its
    validation loss; `selected` (an iterate's index) is starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["step"] for r in curve]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    axes[0].plot(steps, [r["loss"] for r in curve], marker="o", ms=3, label="training robots (step's own)")
    if validation is not None:
        axes[0].plot(range(len(validation)), validation, marker="s", ms=3, label="fixed validation robots")
        if selected is not None:
            axes[0].plot([selected], [validation[selected]], marker="*", ms=12, ls="none", color="k",
                         label=f"selected (iterate {selected})")
    axes[0].set(xlabel="gradient step", ylabel="loss", title="loss at each step's settings")
    axes[0].legend()
    axes[1].plot(steps, [r["mean_vx"] for r in curve], marker="o", ms=3, label="mean v_x")
    axes[1].plot(steps, [r["fall_rate"] for r in curve], marker="x", ms=3, label="fall rate")
    axes[1].set(xlabel="gradient step", title="training robots")
    axes[1].legend()
    rows = [r["settings"] for r in curve] + ([tuned] if tuned is not None else [])
    for k in tune_loss.TUNED:
        axes[2].semilogy(range(len(rows)), [r[k] for r in rows], label=k)
    axes[2].set(xlabel="gradient step", title="settings")
    axes[2].legend()
    fig.suptitle(title)
    fig.tight_layout()
    io.save_figure(fig, path)
    plt.close(fig)
