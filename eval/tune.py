"""`python -m eval --experiment tune --disturbance heavy_load`: RL2AC's settings tuned by gradient.

The paper hand-tunes kappa, lambda0 and k0 per experiment (Sections VI-VII); here they
and Gamma0 are tuned on one disturbance by Adam on the gradient of a disturbed rollout
(eval/tune_loss.py), and compared on held-out robots with two other ways of choosing them:

1. **gradient**: `steps` Adam steps on theta = log(kappa, lambda0, k0, gamma0), from the grid's
   best point (`start="grid"`, the default) or from the paper's settings (`"paper"`: under 19 kg
   every robot falls there within 0.3 s, and the gradient is about 1e-5, a plateau); every step
   draws a fresh batch of training robots (initial states, Table II actuator factors), so the
   gradient is averaged over robots and over steps. The gradient is the pathwise one
   (`--tune-method ad`, reverse mode through the rollout) or that of the loss smoothed over theta
   (`es`: antithetic perturbations, forward rollouts only), which contact's jumps in the loss do
   not fool (eval/tune_loss.py; studies/tune_reliability.py).
2. **grid**: the gain sweep's kappa x lambda0 x k0 x Gamma0 grid (eval/grids.py), each point scored
   by the same loss, forward only, on the first step's training robots; the lowest wins. The
   points run as one program, vmapped in batches of about GRID_ROBOTS robots (`lax.map`).
3. **paper**: the paper's settings for that disturbance.

Adam's iterates (the start, each step's settings, the last) are then scored on one fixed batch of
validation robots (seed + VALIDATION_SEED_OFFSET): each step's training loss is measured on that
step's own robots, so a falling curve there can be the batches' luck, and a pathwise gradient
that cannot see falls (contact's jumps) can walk away from a good start. "tuned" is Adam's last
iterate, "selected" the validation's lowest among the iterates that beat the start by more than
the validation robots' noise (`select_iterate`: a paired, one-sided test per robot, Bonferroni
over the iterates); the start if none does. The lowest of a couple of dozen noisy scores is
partly luck: on one H100 at 256 robots x 5 s, the unguarded lowest under the RF hip torque was
4% below the start on the validation robots and 0.03 m/s slower on held-out ones
(benchmarks/RESULTS.md, "The decision").

The held-out comparison runs the four settings (and PD, "baseline") as one sweep
(eval/sweeps.py) with another seed: mean v_x with its 95% CI, fall rate, tracking error. The
cost of each way is the wall time of its rollouts on this machine.

Writes OUT/tune_<disturbance>[_<condition> with --only][_es with --tune-method es]/results.json,
learning_curve.png and table.md. progress.json there holds the grid's scores and the optimiser's
state after every gradient step (written atomically): the same command, rerun after an
interruption (a device call's time limit), resumes from it.
"""

from __future__ import annotations

import itertools
import statistics
import time
from pathlib import Path
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from eval import batch as batch_lib
from eval import io, sweeps
from eval import tune_loss

# Disturbances `--experiment tune` tunes on: the experiment whose "proposed" condition it takes.
TUNE_DISTURBANCES = ("heavy_load", "leg_torque", "lateral_torque", "slow_motion")
ES_STREAM = 0x7E5  # fold_in tag of the smoothed gradient's perturbations
HELD_OUT_SEED_OFFSET = 1000  # held-out robots: seed + this (training step i: seed + i)
VALIDATION_SEED_OFFSET = 500  # robots that score every Adam iterate, to pick one: seed + this
GRID_ROBOTS = 4096  # robots per vmapped batch of grid points (16 points of 256 robots)
START_FROM = ("grid", "paper")  # where the gradient steps start
START_FLOOR = 0.05  # a grid point's zero setting (kappa = 0: no composite term) starts Adam here
SELECT_ALPHA = 0.05  # selection: the family-wise one-sided level of "this iterate beats the start"


def positive_start(settings: dict, floor: float = START_FLOOR) -> dict:
    """A grid point as Adam's start: theta is log(settings), so every tuned one must be > 0, and the
    grid has kappa = 0 (and may have lambda0 = 0); such a setting starts at `floor` instead."""
    return {k: (float(v) if v > 0 else floor) if k in tune_loss.TUNED else v for k, v in settings.items()}


def _batch(env, cond: sweeps.Condition, num_robots: int, seed: int):
    """(model, in_axes, keys, dists, command, adapt) of num_robots robots of one condition, built as
    the sweeps build theirs (eval/batch.py: robot i of a seed is the same robot everywhere)."""
    rows = [batch_lib.Row(group=0, disturbance=cond.disturbance, command=cond.command, adapt=True, robot=i)
            for i in range(num_robots)]
    b = batch_lib.build(env, rows, seed)
    return b.model, b.in_axes, b.keys, b.disturbance, b.command, b.adapt


def _timed(fn, *args):
    """(fn(*args) with every leaf on the host, wall seconds)."""
    t0 = time.perf_counter()
    out = jax.tree_util.tree_map(np.asarray, fn(*args))
    return out, time.perf_counter() - t0


def gradient_tuning(env, loss_fn, policy, cond, num_robots, steps, lr, seed, clip=1.0, method="ad",
                    sigma=0.1, pairs=8, start=None, resume=None, save=None):
    """Adam on theta from `start` (settings; default cond.settings with the env's Gamma0); returns
    (theta [4], curve rows, cost seconds, bad steps).

    method "ad": the pathwise gradient (reverse mode through the rollout); "es": the gradient of
    the loss smoothed at scale sigma, from `pairs` antithetic pairs of forward rollouts
    (tune_loss.es_gradient), plus one rollout at theta for the curve.
    resume: a `save`d state ({"theta", "opt_state", "curve", "skipped"}) to go on from; save(state)
    is called after every step. Cost: the mean wall time of the steps that did not compile, times
    `steps` (None if every step compiled)."""
    if method not in ("ad", "es"):
        raise ValueError(f"tune: --tune-method={method!r} must be 'ad' or 'es'")
    start = start if start is not None else {"gamma0": float(env.ctrl_params.gamma0), **cond.settings}
    theta = tune_loss.encode(start)
    opt = optax.chain(optax.clip_by_global_norm(clip), optax.adam(lr))
    opt_state = opt.init(theta)
    curve, skipped = [], 0
    if resume is not None:
        theta = jnp.asarray(resume["theta"], theta.dtype)
        leaves, treedef = jax.tree_util.tree_flatten(opt_state)
        if len(resume["opt_state"]) != len(leaves):
            raise ValueError("tune: progress.json's optimiser state does not match this optimiser; "
                             "delete it (or use another --out) to start over")
        opt_state = jax.tree_util.tree_unflatten(
            treedef, [jnp.asarray(v, leaf.dtype).reshape(leaf.shape) for v, leaf in zip(resume["opt_state"], leaves)])
        curve, skipped = list(resume["curve"]), int(resume["skipped"])
        if len(curve) > steps:
            raise ValueError(f"tune: progress.json holds {len(curve)} gradient steps, more than --tune-steps={steps}; "
                             f"pass --tune-steps {len(curve)} or more, or delete it to start over")
    grad_fn = jax.jit(jax.value_and_grad(loss_fn, has_aux=True))
    fwd = jax.jit(loss_fn)
    fwd_many = jax.jit(tune_loss.es_batched(loss_fn)) if method == "es" else None  # the perturbations as one program
    dt, variant = float(env.ctrl_params.dt), env.config.variant
    es_keys = jax.random.fold_in(jax.random.PRNGKey(seed), ES_STREAM)  # not a robot's reset key
    first = True  # this process's first step compiles
    for it in range(len(curve), steps):
        model, _, keys, dists, command, adapt = _batch(env, cond, num_robots, seed + it)
        args = (policy, model, keys, dists, command, adapt)
        t0 = time.perf_counter()
        if method == "ad":
            (loss, aux), grad = jax.tree_util.tree_map(np.asarray, grad_fn(theta, *args))
        else:
            loss, aux = jax.tree_util.tree_map(np.asarray, fwd(theta, *args))
            grad, _ = tune_loss.es_gradient(fwd, theta, jax.random.fold_in(es_keys, it), sigma, pairs, *args,
                                    batched=fwd_many)
            grad = np.asarray(grad)
        wall = time.perf_counter() - t0
        finite = bool(np.all(np.isfinite(grad)))
        curve.append({"step": it, "loss": _finite_or_none(loss), "grad": [_finite_or_none(g) for g in grad],
                      "finite": finite,
                      "mean_vx": float(np.mean(aux["mean_vx"])), "fall_rate": float(np.mean(aux["fell"])),
                      "settings": tune_loss.settings_of(theta, dt, variant), "wall_s": round(wall, 3),
                      **({"compile_s": round(wall, 1)} if first else {})})
        first = False
        if finite:
            updates, opt_state = opt.update(jnp.asarray(grad), opt_state, theta)
            theta = optax.apply_updates(theta, updates)
        else:  # contact can make a gradient non-finite: skip that batch, keep theta
            skipped += 1
        if save is not None:
            save({"theta": np.asarray(theta).tolist(), "curve": curve, "skipped": skipped,
                  "opt_state": [np.asarray(x).ravel().tolist() for x in jax.tree_util.tree_leaves(opt_state)]})
    timed = [r["wall_s"] for r in curve if "compile_s" not in r]
    cost = float(np.mean(timed)) * steps if timed else None
    return theta, curve, cost, skipped


def grid_points(env, grid):
    """The grid's (kappa, lambda0, k0, gamma0) as one Params with [G] leaves (vmap over its points)."""
    points = [env.ctrl_params.replace(kappa=kappa, lambda0=lambda0, k0=k0, gamma0=gamma0)
              for kappa, lambda0, k0, gamma0 in grid]
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x, jnp.float32) for x in xs]), *points)


def score_points(env, params_loss, policy, cond, num_robots, grid, seed, robots_per_batch=GRID_ROBOTS):
    """Settings points scored by the loss on the robots of `seed`, in one program: `lax.map` over
    the points, vmapped in batches of robots_per_batch // num_robots points.
    Returns (loss [G], aux with leaves [G, B] or [G, T], cost seconds, compile seconds)."""
    model, _, keys, dists, command, adapt = _batch(env, cond, num_robots, seed)
    stacked = grid_points(env, grid)
    batch_size = max(1, min(len(grid), robots_per_batch // max(num_robots, 1)))

    def score(points, policy, model, keys, dists, command, adapt):
        return jax.lax.map(lambda p: params_loss(p, policy, model, keys, dists, command, adapt), points,
                           batch_size=batch_size)

    args = (stacked, policy, model, keys, dists, command, adapt)
    t0 = time.perf_counter()
    compiled = jax.jit(score).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    (loss, aux), cost = _timed(compiled, *args)  # loss [G], aux leaves [G, B]
    return loss, aux, cost, compile_s


def grid_tuning(env, params_loss, policy, cond, num_robots, grid, seed, robots_per_batch=GRID_ROBOTS):
    """The grid's points scored by the loss on the first step's robots (score_points), the lowest
    wins. Returns (best, rows, cost seconds, compile seconds)."""
    loss, aux, cost, compile_s = score_points(env, params_loss, policy, cond, num_robots, grid, seed,
                                              robots_per_batch)
    rows = [{"kappa": kappa, "lambda0": lambda0, "k0": k0, "gamma0": gamma0, "loss": _finite_or_none(loss[i]),
             "mean_vx": float(np.mean(aux["mean_vx"][i])), "fall_rate": float(np.mean(aux["fell"][i]))}
            for i, (kappa, lambda0, k0, gamma0) in enumerate(grid)]
    finite = [r for r in rows if r["loss"] is not None]
    if not finite:
        raise RuntimeError("tune: every grid point's loss is non-finite; check the disturbance and --seconds")
    best = min(finite, key=lambda r: r["loss"])
    return {k: best[k] for k in ("kappa", "lambda0", "k0", "gamma0")}, rows, cost, compile_s


def select_iterate(robot_losses, alpha: float = SELECT_ALPHA) -> dict:
    """Which iterate to keep, from every iterate's loss on the same validation robots.

    robot_losses: [N, B], iterate 0 the start. Per robot, d_i = L_i - L_0 (paired: the robots are
    shared, so their own difficulty cancels). Iterate i beats the start when
    mean(d_i) + z * se(d_i) < 0, with z the one-sided normal quantile at alpha / (N - 1)
    (Bonferroni over the N - 1 comparisons). The kept one is the lowest mean among those that beat
    it; the start when none does, or with fewer than 2 robots (no spread to judge by).
    Returns {"step", "lowest" (the unguarded argmin), "z", "diff" [N], "se" [N], "beats_start" [N]}
    (diff/se None where an iterate's loss is not finite)."""
    L = np.asarray(robot_losses, np.float64)
    if L.ndim != 2 or L.shape[0] < 1:
        raise ValueError(f"select_iterate: robot_losses must be [iterates, robots], got shape {L.shape}")
    n, b = L.shape
    finite = np.all(np.isfinite(L), axis=1)
    means = np.where(finite, np.where(finite[:, None], L, 0.0).mean(1), np.inf)
    lowest = int(np.argmin(means))
    z = statistics.NormalDist().inv_cdf(1.0 - alpha / max(n - 1, 1))
    diff, se, beats = [None] * n, [None] * n, [False] * n
    if finite[0]:
        for i in range(n):
            if not finite[i]:
                continue
            d = L[i] - L[0]
            diff[i] = float(d.mean())
            se[i] = float(d.std(ddof=1) / np.sqrt(b)) if b > 1 else None
            beats[i] = i > 0 and se[i] is not None and diff[i] + z * se[i] < 0.0
    winners = [i for i in range(n) if beats[i]]
    step = min(winners, key=lambda i: means[i]) if winners else 0
    return {"step": step, "lowest": lowest, "z": float(z), "alpha": alpha, "diff": diff, "se": se,
            "beats_start": beats}


def validate_iterates(env, params_loss, policy, cond, num_robots, iterates: Sequence[dict], seed):
    """Every Adam iterate (settings dicts, in order; the start first) scored by the loss on one
    fixed batch of robots (seed: neither a training step's nor the held-out ones), in one batched
    program as the grid's. The training loss of step i is measured on step i's own robots, so it
    mixes the settings' effect with the batch's luck; on fixed robots the curve shows what the
    steps did, and select_iterate picks the iterate to keep. Returns (losses [N] (None where not
    finite), select_iterate's dict, cost seconds, compile seconds)."""
    points = [tuple(float(it[k]) for k in tune_loss.TUNED) for it in iterates]
    loss, aux, cost, compile_s = score_points(env, params_loss, policy, cond, num_robots, points, seed)
    losses = [_finite_or_none(x) for x in loss]
    if all(x is None for x in losses):
        raise RuntimeError("tune: every iterate's validation loss is non-finite; check the disturbance and --seconds")
    return losses, select_iterate(aux["robot_loss"]), cost, compile_s


def held_out(cond, candidates: dict, policy, num_robots, seconds, seed, variant):
    """One sweep: PD and each candidate's settings on held-out robots; summary rows by name."""
    conds = [sweeps.Condition(f"{cond.name}|pd", cond.disturbance, command=cond.command, modes=("baseline",))]
    conds += [sweeps.Condition(f"{cond.name}|{name}", cond.disturbance, command=cond.command, settings=s,
                               modes=("proposed",)) for name, s in candidates.items()]
    groups = sweeps.run(conds, policy, num_robots=num_robots, seconds=seconds, seed=seed, variant=variant,
                        warmup=min(1.0, seconds / 4), progress=False)
    return {g.condition.name.split("|", 1)[1]: sweeps.summary_row(g) for g in groups}


def run(policy, policy_label: str, cond: sweeps.Condition, disturbance: str, out: Path, num_robots: int,
        seconds: float, steps: int, lr: float, window: int, seed: int, variant: str,
        grid: Sequence[tuple[float, float, float, float]], method: str = "ad", sigma: float = 0.1, pairs: int = 8,
        start: str = "grid") -> dict:
    """The whole experiment for one disturbance; writes results.json, learning_curve.png, table.md
    (and progress.json, from which a rerun of the same settings resumes)."""
    if not 1 <= steps < VALIDATION_SEED_OFFSET:
        raise ValueError(f"tune: --tune-steps={steps} must be in [1, {VALIDATION_SEED_OFFSET}) (step i draws "
                         f"the robots of seed + i; the validation robots are seed + {VALIDATION_SEED_OFFSET})")
    if not lr > 0:
        raise ValueError(f"tune: --tune-lr={lr} must be > 0")
    if window < 0:
        raise ValueError(f"tune: --tune-window={window} must be >= 0 (0: the whole horizon)")
    if start not in START_FROM:
        raise ValueError(f"tune: --tune-from={start!r} must be one of {', '.join(START_FROM)}")
    env = tune_loss.tuning_env(remat=True, variant=variant)
    num_steps = max(1, int(round(seconds / env.dt)))
    if window and num_steps % window:
        raise ValueError(f"tune: {seconds:g} s is {num_steps} policy steps, not a multiple of "
                         f"--tune-window={window}; pick a window that divides it")
    cfg = tune_loss.LossConfig(window=window)
    model, in_axes = _batch(env, cond, num_robots, seed)[:2]
    loss_fn = tune_loss.make_loss(env, in_axes, num_steps, cfg)
    params_loss = tune_loss.make_params_loss(env, in_axes, num_steps, cfg)
    gamma0 = float(env.ctrl_params.gamma0)  # the paper does not give Gamma0: the env's default for it
    paper = {**cond.settings, "gamma0": gamma0}
    key = {"policy": policy_label, "condition": cond.name, "num_robots": num_robots, "seconds": seconds, "lr": lr,
           "window": window, "method": method, "sigma": sigma, "pairs": pairs, "seed": seed, "variant": variant,
           "start": start, "grid": [list(g) for g in grid]}
    progress_path = out / "progress.json"
    progress = _load_progress(progress_path, key)
    if progress["grid"] is None:
        grid_best, grid_rows, grid_cost, grid_compile = grid_tuning(env, params_loss, policy, cond, num_robots, grid,
                                                                    seed)
        progress["grid"] = {"best": grid_best, "rows": grid_rows, "cost": grid_cost, "compile_s": grid_compile}
        io.write_json(progress_path, progress)
    else:
        print(f"tune: the grid's scores from {progress_path}", flush=True)
    grid_best = progress["grid"]["best"]
    if progress["gradient"] is not None:
        print(f"tune: resuming from gradient step {len(progress['gradient']['curve'])} of {steps} ({progress_path})",
              flush=True)

    def save(state):
        progress["gradient"] = state
        io.write_json(progress_path, progress)

    theta, curve, grad_cost, skipped = gradient_tuning(
        env, loss_fn, policy, cond, num_robots, steps, lr, seed, method=method, sigma=sigma, pairs=pairs,
        start=positive_start(grid_best) if start == "grid" else paper, resume=progress["gradient"], save=save)
    tuned = tune_loss.settings_of(theta, float(env.ctrl_params.dt), variant)
    # every iterate (the start, each step's, the last) on fixed validation robots; "selected" is select_iterate's pick
    iterates = [r["settings"] for r in curve] + [tuned]
    val_losses, pick, val_cost, val_compile = validate_iterates(
        env, params_loss, policy, cond, num_robots, iterates, seed + VALIDATION_SEED_OFFSET)
    val_index = pick["step"]
    for row, v in zip(curve, val_losses):
        row["validation_loss"] = v
    selected = iterates[val_index]
    candidates = {"paper": paper, "grid_best": grid_best, "tuned": tuned, "selected": selected}
    payload = {
        "experiment": f"tune_{disturbance}",
        "disturbance": disturbance,
        "condition": cond.name,
        "tuned": tuned,
        "selected": selected,
        "selection": {"of": len(iterates), "validation_losses": val_losses,
                      "seed": seed + VALIDATION_SEED_OFFSET, "num_robots": num_robots, **pick},
        "grid_best": grid_best,
        "paper": paper,
        "held_out": None,  # filled below; written first so a failing sweep loses no tuning
        "curve": curve,
        "grid": progress["grid"]["rows"],
        "cost_s": {"gradient": _round(grad_cost), "grid": _round(progress["grid"]["cost"]),
                   "selection": _round(val_cost)},
        "compile_s": {"grid": _round(progress["grid"]["compile_s"]), "selection": _round(val_compile),
                      "gradient": next((r["compile_s"] for r in curve if "compile_s" in r), None)},
        "skipped_steps": skipped,
        "settings": {"policy": policy_label, "num_robots": num_robots, "seconds": seconds, "steps": steps,
                     "lr": lr, "window": window, "method": method, "sigma": sigma, "pairs": pairs, "seed": seed,
                     "start": start, "held_out_seed": seed + HELD_OUT_SEED_OFFSET,
                     "validation_seed": seed + VALIDATION_SEED_OFFSET, "variant": variant,
                     "device": io.device_info()},
    }
    io.write_json(out / "results.json", payload)
    t0 = time.perf_counter()
    payload["held_out"] = held_out(cond, candidates, policy, num_robots, seconds, seed + HELD_OUT_SEED_OFFSET,
                                   variant)
    payload["cost_s"]["held_out"] = _round(time.perf_counter() - t0)  # compile included
    io.write_json(out / "results.json", payload)
    plot_curve(curve, out / "learning_curve.png", f"Tuning RL2AC by gradient: {disturbance} ({cond.name})",
               tuned=tuned, validation=val_losses, selected=val_index)
    io.write_text(out / "table.md", "\n".join(report(payload)) + "\n")
    return payload


def _load_progress(path: Path, key: dict) -> dict:
    """progress.json's content if it was written for these settings, else a fresh one; a corrupt file
    is a one-line error (it is written atomically, so only a hand edit breaks it)."""
    import json

    fresh = {"key": key, "grid": None, "gradient": None}
    if not path.exists():
        return fresh
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"tune: {path} is not readable JSON ({e}); delete it to start over") from None
    if old.get("key") != json.loads(json.dumps(key)):
        print(f"tune: {path} was written for other settings; starting over", flush=True)
        return fresh
    return {"key": key, "grid": old.get("grid"), "gradient": old.get("gradient")}


def report(payload: dict) -> list[str]:
    """table.md: the held-out comparison and what each way of tuning cost."""
    s = payload["settings"]
    lines = [f"# tune_{payload['disturbance']}: RL2AC settings by gradient vs grid vs paper", "",
             f"Condition: {payload.get('condition', payload['disturbance'])}. Policy: {s['policy']}. Tuned on "
             f"{s['num_robots']} robots x {s['steps']} steps of {s['seconds']:g} s "
             f"(gradient {_method(s)}, from the {s.get('start', 'paper')} settings, seed {s['seed']}, window "
             f"{s['window'] or 'none'}); held out: {s['num_robots']} robots, seed "
             f"{s['held_out_seed']}. Device: {io.device_label(s['device']) if isinstance(s['device'], dict) else s['device']}."]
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


def _finite_or_none(x):
    """A float for results.json, None where not finite (strict JSON has no NaN)."""
    x = float(x)
    return x if np.isfinite(x) else None


def _round(x):
    return None if x is None else round(x, 2)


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


def main(args) -> dict:
    """The `python -m eval --experiment tune` runner (Experiment.run): the condition of
    --disturbance's experiment, the gain sweep's grid, the policy of --checkpoint."""
    from eval import conditions, paper, policies

    name = getattr(args, "disturbance", "heavy_load")
    if name not in TUNE_DISTURBANCES:
        raise SystemExit(f"error: unknown --disturbance {name!r}; choose from: {', '.join(TUNE_DISTURBANCES)}")
    conds = [c for c in paper.CONDITIONS[name]() if "proposed" in c.modes]
    only = getattr(args, "only", None)
    if only:  # --only NAME: tune on that condition of the experiment (e.g. rf_torque_hip_mirrored)
        cond = next((c for c in conds if c.name == only.strip()), None)
        if cond is None:
            raise SystemExit(f"error: --only {only!r} names no condition of {name} that runs RL2AC; choose from: "
                             f"{', '.join(c.name for c in conds)}")
    else:
        cond = next((c for c in conds if c.value == 0.2), conds[0])  # slow_motion: Fig. 19's 0.2 m/s
    policy, label = policies.resolve_or_exit(args.checkpoint)
    seconds = args.seconds if args.seconds is not None else 5.0
    grid = [(float(a), float(b), float(c), conditions.gamma0(c, start)) for a, b, c, start in
            itertools.product(conditions.GRID_KAPPA, conditions.GRID_LAMBDA0, conditions.GRID_K0,
                              conditions.GRID_START)]
    # one folder (and progress.json) per condition and gradient: an "es" run keeps the "ad" one's results
    folder = f"tune_{name}" + (f"_{cond.name}" if only else "") + ("_es" if args.tune_method == "es" else "")
    payload = run(policy, label, cond, name, Path(args.out) / folder, num_robots=args.num_robots,
                  seconds=seconds, steps=args.tune_steps, lr=args.tune_lr, window=args.tune_window,
                  seed=args.seed, variant=args.variant, grid=grid, method=args.tune_method,
                  sigma=args.tune_sigma, pairs=args.tune_pairs, start=getattr(args, "tune_from", "grid"))
    print("\n".join(report(payload)))
    print(f"wrote {args.out}/{folder}/ (results.json, learning_curve.png, table.md)")
    return payload
