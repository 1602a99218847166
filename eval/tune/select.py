"""Which Adam iterate to keep (scored on fixed validation robots, a paired test against the start),
and the held-out sweep that compares the ways of choosing the settings."""

from __future__ import annotations

import statistics
from typing import Sequence

import numpy as np

from eval import sweeps
from eval.conditions import GridPoint
from eval.tune import loss as tune_loss
from eval.tune.config import SELECT_ALPHA, _finite_or_none
from eval.tune.grid import score_points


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
    def named(name):  # the condition's name in results: "<disturbance>|<candidate>"
        return GridPoint(cond.name, (("tag", name),)).name

    conds = [sweeps.Condition(named("pd"), cond.disturbance, command=cond.command, modes=("baseline",))]
    conds += [sweeps.Condition(named(name), cond.disturbance, command=cond.command, settings=s,
                               modes=("proposed",)) for name, s in candidates.items()]
    candidate = {c.name: name for c, name in zip(conds, ["pd", *candidates])}
    groups = sweeps.run(conds, policy, num_robots=num_robots, seconds=seconds, seed=seed, variant=variant,
                        warmup=min(1.0, seconds / 4), progress=False)
    return {candidate[g.condition.name]: sweeps.summary_row(g) for g in groups}
