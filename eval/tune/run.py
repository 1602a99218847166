"""`python -m eval --experiment tune`: the grid, Adam's steps, the selection and the held-out sweep
for one disturbance, resumable from progress.json."""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path
from typing import Sequence

from eval import io, sweeps
from eval.tune import loss as tune_loss
from eval.tune.config import (HELD_OUT_SEED_OFFSET, TUNE_DISTURBANCES, VALIDATION_SEED_OFFSET, TuneConfig,
                              _round)
from eval.tune.gradient import _batch, gradient_tuning, positive_start
from eval.tune.grid import grid_tuning
from eval.tune.report import plot_curve, report
from eval.tune.select import held_out, validate_iterates


def run(policy, policy_label: str, cond: sweeps.Condition, disturbance: str, out: Path, config: TuneConfig,
        grid: Sequence[tuple[float, float, float, float]]) -> dict:
    """The whole experiment for one disturbance; writes results.json, learning_curve.png, table.md
    (and progress.json, from which a rerun of the same settings resumes)."""
    num_robots, seconds, steps, lr, window, seed = (config.num_robots, config.seconds, config.steps, config.lr,
                                                    config.window, config.seed)
    variant, method, sigma, pairs, start = config.variant, config.method, config.sigma, config.pairs, config.start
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
    # the device label of the run that computed each stage (a run resumed on another machine mixes them)
    here = io.device_label(io.device_info())
    devices = progress.setdefault("devices", {})
    if progress["grid"] is None:
        grid_best, grid_rows, grid_cost, grid_compile = grid_tuning(env, params_loss, policy, cond, num_robots, grid,
                                                                    seed)
        progress["grid"] = {"best": grid_best, "rows": grid_rows, "cost": grid_cost, "compile_s": grid_compile}
        devices["grid"] = here
        io.write_json(progress_path, progress)
    else:
        print(f"tune: the grid's scores from {progress_path}", flush=True)
    grid_best = progress["grid"]["best"]
    if progress["gradient"] is not None:
        print(f"tune: resuming from gradient step {len(progress['gradient']['curve'])} of {steps} ({progress_path})",
              flush=True)

    def save(state):
        progress["gradient"] = state
        progress.pop("selection", None)  # scored for the iterates before this step
        devices["gradient"] = here
        io.write_json(progress_path, progress)

    theta, curve, grad_cost, skipped = gradient_tuning(
        env, loss_fn, policy, cond, num_robots, steps, lr, seed, method=method, sigma=sigma, pairs=pairs,
        start=positive_start(grid_best) if start == "grid" else paper, resume=progress["gradient"], save=save)
    tuned = tune_loss.settings_of(theta, float(env.ctrl_params.dt), variant)
    # every iterate (the start, each step's, the last) on fixed validation robots; "selected" is select_iterate's pick
    iterates = [r["settings"] for r in curve] + [tuned]
    done = progress.get("selection")
    if done is not None and done["iterates"] == json.loads(json.dumps(iterates)):  # the same iterates scored
        print(f"tune: the validation robots' scores from {progress_path}", flush=True)
        val_losses, pick, val_cost, val_compile = (done[k] for k in ("losses", "pick", "cost", "compile_s"))
    else:
        val_losses, pick, val_cost, val_compile = validate_iterates(
            env, params_loss, policy, cond, num_robots, iterates, seed + VALIDATION_SEED_OFFSET)
        progress["selection"] = {"iterates": iterates, "losses": val_losses, "pick": pick, "cost": val_cost,
                                 "compile_s": val_compile}
        devices["selection"] = here
        io.write_json(progress_path, progress)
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
                     "device": io.device_info(), "stage_devices": {**devices, "held_out": here}},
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


# The settings only the gradient's steps depend on: a rerun that changes no other setting keeps
# the grid's scores (the same robots, points and loss; a truncation window changes the gradient,
# not the loss) and starts the gradient over.
GRADIENT_SETTINGS = ("lr", "window", "method", "sigma", "pairs", "start")


def _load_progress(path: Path, key: dict) -> dict:
    """progress.json's content if it was written for these settings; its grid alone if only
    GRADIENT_SETTINGS differ; else a fresh one. A corrupt file is a one-line error (it is written
    atomically, so only a hand edit breaks it)."""
    fresh = {"key": key, "grid": None, "gradient": None}
    if not path.exists():
        return fresh
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"tune: {path} is not readable JSON ({e}); delete it to start over") from None
    old_key, new_key = old.get("key") or {}, json.loads(json.dumps(key))
    if old_key == new_key:  # every stage done so far is kept (with the device each ran on)
        return {"key": key, "grid": old.get("grid"), "gradient": old.get("gradient"),
                "selection": old.get("selection"), "devices": old.get("devices") or {}}
    grid_part = lambda k: {n: v for n, v in k.items() if n not in GRADIENT_SETTINGS}  # noqa: E731
    if old.get("grid") is not None and grid_part(old_key) == grid_part(new_key):
        print(f"tune: {path} was written for other gradient settings; the grid's scores are kept, "
              "the gradient starts over", flush=True)
        devices = {k: v for k, v in (old.get("devices") or {}).items() if k == "grid"}
        return {"key": key, "grid": old["grid"], "gradient": None, "devices": devices}
    print(f"tune: {path} was written for other settings; starting over", flush=True)
    return fresh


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
    config = TuneConfig(num_robots=args.num_robots, seconds=seconds, steps=args.tune_steps, lr=args.tune_lr,
                        window=args.tune_window, seed=args.seed, variant=args.variant, method=args.tune_method,
                        sigma=args.tune_sigma, pairs=args.tune_pairs, start=getattr(args, "tune_from", "grid"))
    payload = run(policy, label, cond, name, Path(args.out) / folder, config, grid)
    print("\n".join(report(payload)))
    print(f"wrote {args.out}/{folder}/ (results.json, learning_curve.png, table.md)")
    return payload
