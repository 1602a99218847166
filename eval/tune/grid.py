"""The gain sweep's grid of settings, scored by the tuning loss in one vmapped program."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from eval import conditions, programs
from eval.tune import loss as tune_loss
from eval.tune.config import GRID_ROBOTS, _finite_or_none
from eval.tune.gradient import _batch, _timed


# points per chunk at most: the gain sweep's grid (kappa x lambda0 x k0 x start, 120 points), so with
# a few robots per point the whole grid is one call
GRID_POINTS = len(conditions.GRID_KAPPA) * len(conditions.GRID_LAMBDA0) * len(conditions.GRID_K0) * len(
    conditions.GRID_START)


def grid_points(env, grid):
    """The grid's (kappa, lambda0, k0, gamma0) as one Params with [G] leaves (vmap over its points)."""
    points = [env.ctrl_params.replace(kappa=kappa, lambda0=lambda0, k0=k0, gamma0=gamma0)
              for kappa, lambda0, k0, gamma0 in grid]
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x, jnp.float32) for x in xs]), *points)


def score_points(env, params_loss, policy, cond, num_robots, grid, seed, robots_per_batch=GRID_ROBOTS):
    """Settings points scored by the loss on the robots of `seed`: one program vmapped over a chunk
    of robots_per_batch // num_robots points (capped at the grid's size, GRID_POINTS), run over the
    chunks (the last one padded with its final point). The grid and the validation of Adam's
    iterates have the same chunk, so they run one compiled program.
    Returns (loss [G], aux with leaves [G, B] or [G, T], cost seconds, compile seconds: 0 when the
    program was built earlier in the process)."""
    model, _, keys, dists, command, adapt = _batch(env, cond, num_robots, seed)
    chunk = max(1, min(GRID_POINTS, robots_per_batch // max(num_robots, 1)))
    padded = list(grid) + [grid[-1]] * (-len(grid) % chunk)
    stacked = grid_points(env, padded)  # leaves [ceil(G / chunk) * chunk]
    args = (policy, model, keys, dists, command, adapt)
    first = jax.tree_util.tree_map(lambda x: x[:chunk], stacked)
    key = (params_loss, chunk, programs.shapes_key((first, args)))
    t0 = time.perf_counter()
    compiled = tune_loss.memo("score", key, lambda: jax.jit(jax.vmap(params_loss, in_axes=(0,) + (None,) * len(args)))
                              .lower(first, *args).compile())
    compile_s = time.perf_counter() - t0

    def run_all(stacked, *args):
        outs = [compiled(jax.tree_util.tree_map(lambda x: x[i:i + chunk], stacked), *args)
                for i in range(0, len(padded), chunk)]
        return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs)[:len(grid)], *outs)

    (loss, aux), cost = _timed(run_all, stacked, *args)  # loss [G], aux leaves [G, B]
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
