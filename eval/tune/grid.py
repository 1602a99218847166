"""The gain sweep's grid of settings, scored by the tuning loss in one vmapped program."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from eval.tune.config import GRID_ROBOTS, _finite_or_none
from eval.tune.gradient import _batch, _timed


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
