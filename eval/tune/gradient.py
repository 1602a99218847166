"""Adam on theta = log(kappa, lambda0, k0, gamma0) with the gradient of a disturbed rollout's loss
(eval/tune/loss.py): pathwise ("ad") or smoothed ("es"), each step on a fresh batch of robots."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from eval import batch as batch_lib
from eval import sweeps
from eval.tune import loss as tune_loss
from eval.tune.config import ES_STREAM, START_FLOOR, _finite_or_none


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
    (tune_loss.es_gradient), theta itself in the same batch for the curve.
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
    # one jitted program per loss function (tune_loss.memo): a rerun in the process traces nothing again
    grad_fn = tune_loss.memo("value_and_grad", (loss_fn,), lambda: jax.jit(jax.value_and_grad(loss_fn, has_aux=True)))
    # "es": theta and its 2 pairs perturbations as one vmapped program
    fwd_many = tune_loss.memo("batched", (loss_fn,), lambda: jax.jit(tune_loss.es_batched(loss_fn))) \
        if method == "es" else None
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
            eps, thetas = tune_loss.es_perturbations(theta, jax.random.fold_in(es_keys, it), sigma, pairs)
            losses, auxes = fwd_many(jnp.concatenate([theta[None], thetas]), *args)  # [1 + 2 pairs]
            grad = np.asarray(tune_loss.es_estimate(losses[1:], eps, sigma))
            loss, aux = jax.tree_util.tree_map(lambda x: np.asarray(x[0]), (losses, auxes))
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
