"""The training-scale study: does RL2AC's benefit shrink, hold or grow as the policy gets stronger?

The paper's experiments at the paper's settings (Section VI: Baseline is PD, Proposed is RL2AC
with the experiment's κ, λ0, k0) on every snapshot of one training run (`python -m train
--snapshot-steps ...`; shipped as checkpoints/scale/<env steps>/), in one batched rollout per
chunk of robots. The snapshots share their networks, so their parameters are stacked along an
axis (`rl2ac_jax.policy.stack`) and snapshot p runs the p-th block of the batch. Robot i is the
same robot (start pose, Table II factors, observation noise: eval/batch.py) in every condition,
mode and snapshot, so Proposed - Baseline is a paired difference, robot by robot.

    python -m eval --experiment scale --checkpoints checkpoints/scale --num-robots 256 --out results

Writes OUT/scale/results.json (a row per snapshot, condition and mode, as the sweeps write them,
plus "env_steps"; and "paired": Proposed - Baseline in mean v_x and in fall rate with 95% CIs),
scale.csv, scale.png (v_x, fall rate and the paired difference against env steps, one line per
experiment) and table.md.
"""

from __future__ import annotations

import dataclasses
import pathlib
import time
from typing import Sequence

import jax
import numpy as np

from eval import batch as batch_lib
from eval import io, metrics, programs, sweeps
from rl2ac_jax import checkpoint_io
from rl2ac_jax import policy as policy_lib
from rl2ac_jax import sharding
from rl2ac_jax.checkpoint_io import CheckpointError

DEFAULT_SNAPSHOTS = policy_lib.DEFAULT_CHECKPOINT.parent / "scale"

# (experiment, its condition) at the paper's settings: 19 kg; payloads 0-15 kg; the RF-leg torque
# as written; the 3 kg lateral dumbbell; 0.2 m/s under the sim-to-real gap.
PICKS = (("heavy_load", "payload_19kg"), ("payload_sweep", "payload_+0kg"), ("payload_sweep", "payload_+5kg"),
         ("payload_sweep", "payload_+10kg"), ("payload_sweep", "payload_+15kg"), ("leg_torque", "rf_torque"),
         ("lateral_torque", "dumbbell_3kg_right"), ("slow_motion", "cmd_0.20"))
MODES = ("baseline", "proposed")


def conditions(picks: Sequence[tuple[str, str]] = PICKS) -> list[sweeps.Condition]:
    """The picked conditions, named "<experiment>/<condition>", with modes Baseline and Proposed."""
    from eval import experiments  # the experiments' own conditions, so the settings are theirs

    out = []
    for exp, name in picks:
        found = [c for c in experiments.REGISTRY[exp].conditions() if c.name == name]
        if not found:
            raise ValueError(f"scale: {exp} has no condition {name!r}")
        out.append(dataclasses.replace(found[0], name=f"{exp}/{name}", modes=MODES))
    return out


@dataclasses.dataclass(frozen=True)
class Snapshot:
    path: pathlib.Path
    env_steps: int
    iteration: int


def find_snapshots(folder: str | pathlib.Path) -> list[Snapshot]:
    """The policy folders directly under `folder` (each loadable by --checkpoint), by env steps.

    Raises CheckpointError (one line) when the folder is missing or holds none."""
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise CheckpointError(f"{folder} is not a folder of snapshots (pass --checkpoints DIR, e.g. "
                              f"a run's snapshots/ or {DEFAULT_SNAPSHOTS})")
    found = []
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        try:
            meta = checkpoint_io.read_meta(checkpoint_io.find_checkpoint(sub))
        except CheckpointError:
            continue
        found.append(Snapshot(sub, int(meta.get("env_steps", -1)), int(meta.get("iteration", -1))))
    if not found:
        raise CheckpointError(f"{folder} holds no policy folder (python -m train --snapshot-steps writes "
                              "them under RUN/snapshots/)")
    return sorted(found, key=lambda s: (s.env_steps, s.path.name))


def rollouts(conds: Sequence[sweeps.Condition], policies: Sequence[policy_lib.Policy], num_robots: int,
             seconds: float, seed: int = 0, variant: str = "diagonal", max_batch: int = 8192,
             warmup: float = 1.0, shard: bool = True, fall_height: float | None = None) -> list[list[sweeps.Group]]:
    """Groups [snapshot][group] of every (condition, mode) under every policy, in one program.

    Each chunk holds the same m rows once per policy, policy-major (block p: policy p), so a
    chunk is P m robots with P m <= max_batch (at least one row per policy). fall_height: the
    trunk-height fall rule in m (None: the evaluation's, programs.EVAL_FALL_HEIGHT)."""
    stacked, P = policy_lib.stack(list(policies)), len(policies)
    groups, rs = sweeps.rows(conds, num_robots)
    config = programs.eval_config("rl2ac", variant, "flat", **({} if fall_height is None else {"fall_height": fall_height}))
    env = programs.env(config)
    dt, steps = env.dt, int(round(seconds / env.dt))
    devices = jax.device_count() if shard else 1
    B = len(rs)
    m = sweeps.chunk_size(B, max(1, max_batch // P))
    while (P * m) % devices:  # the chunk's robots split evenly over the devices
        m += 1
    per_policy = [[] for _ in range(P)]
    for start in range(0, B, m):
        idx = [min(i, B - 1) for i in range(start, start + m)]  # pad the last chunk
        b = batch_lib.build(env, [rs[i] for i in idx] * P, seed)  # keys from (seed, row.robot): paired
        program = programs.compiled(config, b, steps)
        model, state = b.model, program.start(b)
        if shard:
            model, state = sharding.shard_batch((model, state), P * m)
        _, rec = program.rollout(sharding.replicate(stacked) if shard else stacked, model, state)
        rec = jax.tree_util.tree_map(np.asarray, rec)  # [T, P m, ...]
        real = min(m, B - start)
        for p in range(P):
            per_policy[p].append(jax.tree_util.tree_map(lambda x: x[:, p * m:p * m + real], rec))
    gidx = np.array([r.group for r in rs])
    out = []
    for chunks in per_policy:
        rec = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=1), *chunks)
        out.append([sweeps.group(cond, mode, jax.tree_util.tree_map(lambda x: x[:, gidx == gi], rec), dt, warmup)
                    for gi, (cond, mode) in enumerate(groups)])
    return out


def paired(groups: Sequence[sweeps.Group]) -> list[dict]:
    """Proposed - Baseline per condition, robot by robot: mean v_x and fall (0/1), with 95% CIs."""
    by = {(g.condition.name, g.mode): g for g in groups}
    out = []
    for name in dict.fromkeys(g.condition.name for g in groups):
        base, prop = by.get((name, "baseline")), by.get((name, "proposed"))
        if base is None or prop is None:
            continue
        d_vx, vx_ci = metrics.mean_ci95(prop.per_robot["mean_vx"] - base.per_robot["mean_vx"])
        d_fall, fall_ci = metrics.mean_ci95(prop.per_robot["fell"].astype(float) - base.per_robot["fell"].astype(float))
        out.append({"condition": name, "num_robots": int(base.per_robot["mean_vx"].size),
                    "d_mean_vx": d_vx, "d_mean_vx_ci95": list(vx_ci),
                    "d_fall_rate": d_fall, "d_fall_rate_ci95": list(fall_ci)})
    return out


def run(args) -> dict:
    """`python -m eval --experiment scale`: every snapshot under --checkpoints, the PICKS."""
    seconds = args.seconds if args.seconds is not None else 10.0
    folder = getattr(args, "checkpoints", None) or DEFAULT_SNAPSHOTS
    try:
        snaps = find_snapshots(folder)
        policies = [policy_lib.load_policy(s.path) for s in snaps]
    except (CheckpointError, ValueError) as e:
        raise ValueError(str(e).splitlines()[0]) from None
    conds = conditions()
    if getattr(args, "only", None):
        wanted = {n.strip() for n in args.only.split(",") if n.strip()}
        conds = [c for c in conds if c.name in wanted or c.name.split("/")[0] in wanted]
        if not conds:
            raise ValueError(f"scale has no condition among {args.only!r}; choose from: "
                             f"{', '.join(f'{e}/{c}' for e, c in PICKS)} (or an experiment name)")
    fall_height = getattr(args, "fall_height", None)  # None: the evaluation's rule
    t0 = time.perf_counter()
    per = rollouts(conds, policies, args.num_robots, seconds, seed=args.seed, variant=args.variant,
                   max_batch=getattr(args, "max_batch", 8192), warmup=min(1.0, seconds / 4), fall_height=fall_height)
    rows, pairs = [], []
    for snap, groups in zip(snaps, per):
        extra = {"snapshot": str(snap.path), "env_steps": snap.env_steps, "iteration": snap.iteration}
        rows += [{**sweeps.summary_row(g), **extra} for g in groups]
        pairs += [{**p, **extra} for p in paired(groups)]
    settings = {"seconds": seconds, "num_robots": args.num_robots, "seed": args.seed, "variant": args.variant,
                "checkpoints": str(folder), "snapshots": [str(s.path) for s in snaps],
                "fall_height": programs.EVAL_FALL_HEIGHT if fall_height is None else fall_height,
                "wall_s": round(time.perf_counter() - t0, 2), "device": io.device_info(),
                "paper": "not in the paper: the paper's settings on snapshots of one training run"}
    payload = {"experiment": "scale", "rows": rows, "paired": pairs, "settings": settings}
    out = pathlib.Path(args.out) / "scale"
    io.write_json(out / "results.json", payload)
    write_report(payload, out)
    return payload


def write_report(payload: dict, out: pathlib.Path) -> None:
    """scale.csv, table.md and scale.png of a results.json payload."""
    rows, pairs = payload["rows"], payload["paired"]
    io.write_csv(out / "scale.csv", ["condition", "mode", "env_steps", "mean_vx", "vx_lo", "vx_hi", "fall_rate",
                                     "time_to_fall", "tracking_error"],
                 [[r["condition"], r["mode"], r["env_steps"], r["mean_vx"], *r["vx_ci95"], r["fall_rate"],
                   r["time_to_fall"], r["tracking_error"]] for r in rows])
    s = payload["settings"]
    md = [f"# scale: the paper's settings on {len(s['snapshots'])} snapshots of one training run", "",
          f"{s['num_robots']} robots per row, {s['seconds']:g} s, seed {s['seed']}, on "
          f"{io.device_label(s['device'])}. A fallen robot counts as 0 m/s from its fall on. "
          "Δ = Proposed - Baseline on the same robots (paired), 95% CI.", ""]
    by = {(r["condition"], r["mode"], r["env_steps"]): r for r in rows}
    for name in dict.fromkeys(p["condition"] for p in pairs):
        md += [f"## {name}", "", "| env steps | Baseline v_x (falls) | Proposed v_x (falls) | Δ v_x [95% CI] "
               "| Δ fall rate [95% CI] |", "|---:|---|---|---|---|"]
        for p in (p for p in pairs if p["condition"] == name):
            b, q = by[(name, "baseline", p["env_steps"])], by[(name, "proposed", p["env_steps"])]
            md.append(f"| {p['env_steps'] / 1e6:.1f}M | {b['mean_vx']:.3f} ({b['fall_rate']:.2f}) "
                      f"| {q['mean_vx']:.3f} ({q['fall_rate']:.2f}) "
                      f"| {p['d_mean_vx']:+.3f} [{p['d_mean_vx_ci95'][0]:+.3f}, {p['d_mean_vx_ci95'][1]:+.3f}] "
                      f"| {p['d_fall_rate']:+.2f} [{p['d_fall_rate_ci95'][0]:+.2f}, {p['d_fall_rate_ci95'][1]:+.2f}] |")
        md.append("")
    io.write_text(out / "table.md", "\n".join(md) + "\n")
    plot(payload, out / "scale.png")


def plot(payload: dict, path) -> None:
    """v_x, fall rate and the paired Δ v_x against env steps; one colour per condition, Baseline
    dashed, Proposed solid."""
    from eval import plots  # matplotlib (Agg)

    plt = plots.plt
    rows, pairs = payload["rows"], payload["paired"]
    names = list(dict.fromkeys(p["condition"] for p in pairs))
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.8))
    cmap = plt.get_cmap("tab10")
    for i, name in enumerate(names):
        col = cmap(i % 10)
        for mode, ls in (("baseline", "--"), ("proposed", "-")):
            rs = sorted((r for r in rows if r["condition"] == name and r["mode"] == mode), key=lambda r: r["env_steps"])
            x = [r["env_steps"] / 1e6 for r in rs]
            axes[0].plot(x, [r["mean_vx"] for r in rs], ls, color=col, marker="o", ms=3,
                         label=f"{name} ({mode})" if mode == "proposed" else None)
            axes[1].plot(x, [r["fall_rate"] for r in rs], ls, color=col, marker="o", ms=3)
        ps = sorted((p for p in pairs if p["condition"] == name), key=lambda p: p["env_steps"])
        x = [p["env_steps"] / 1e6 for p in ps]
        axes[2].plot(x, [p["d_mean_vx"] for p in ps], color=col, marker="o", ms=3, label=name)
        axes[2].fill_between(x, [p["d_mean_vx_ci95"][0] for p in ps], [p["d_mean_vx_ci95"][1] for p in ps],
                             color=col, alpha=0.15)
    ticks = sorted({r["env_steps"] / 1e6 for r in rows})
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xticks(ticks, [f"{t:.0f}M" for t in ticks], rotation=45)
        ax.minorticks_off()
        ax.set_xlabel("env steps of the snapshot")
    axes[0].set(ylabel="mean v_x (m/s), a fallen robot counts 0", title="v_x: Proposed solid, Baseline dashed")
    axes[1].set(ylabel="fall rate", title="falls: Proposed solid, Baseline dashed")
    axes[2].axhline(0.0, color="k", lw=0.8)
    axes[2].set(ylabel="Δ v_x, Proposed - Baseline (m/s)", title="paired difference, 95% CI")
    handles, labels = axes[2].get_legend_handles_labels()  # below the panels, clear of the lines
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.03 + 0.04 * ((len(labels) + 3) // 4), 1, 1))
    io.save_figure(fig, path)
    plt.close(fig)
