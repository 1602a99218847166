"""A grid condition's points, and its metrics with the grid's axes.

A Condition (eval/sweeps.py) with a grid {axis: values}, the first axis slowest, runs at every
point of the product of the values (`points`), each point a condition of its own, named by its
GridPoint (eval/conditions.py), e.g. "payload_10kg|k1.2|l1.0|k0200.0|fast", with the point's
settings (`point_settings`) set on top of the condition's: "start" sets Γ0 from the point's k0
(conditions.gamma0); "law" names the law whose settings the point's other coordinates set
("rl2ac": RL2AC's settings, another: its law_settings; the law's word leads the point's name);
any other axis is a field of those settings (RL2AC's without a "law" axis: rl2ac_jax/controller.py
Params). A new axis is one more entry in the grid's dict.

The runs come back as one Group per point and mode, which knows its grid condition and its index
in the grid (sweeps.Group.grid_condition, .grid_index); `grid_metrics` gives a metric of a grid
condition's groups back as an array with the grid's axes, [len(axis 0), len(axis 1), ...].
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from eval.conditions import GridPoint, gamma0


def point_settings(coords: tuple, settings: dict) -> dict:
    """The settings a grid point's coordinates ((axis, value), ...) set, in the grid's order: each
    coordinate a field, "start" Γ0 from the point's k0 (or that of `settings`, the condition's),
    "law" none."""
    k0 = dict(coords).get("k0", settings.get("k0"))
    return {("gamma0" if axis == "start" else axis): (gamma0(k0, v) if axis == "start" else v)
            for axis, v in coords if axis != "law"}


def points(cond) -> list[tuple]:
    """[(point, index)] of a grid condition, the first axis slowest (itertools.product's order):
    each point the condition at one point of its grid (no grid of its own, named by its GridPoint,
    the point's settings on top of the condition's), index its place in the grid (one index per
    axis). A condition without a grid is its one point: [(cond, ())]."""
    if not cond.grid:
        return [(cond, ())]
    axes = cond.grid
    out = []
    for index in itertools.product(*(range(len(v)) for v in axes.values())):
        coords = tuple((axis, axes[axis][i]) for axis, i in zip(axes, index))
        law = dict(coords).get("law", "rl2ac")
        s = point_settings(coords, cond.settings)
        if law == "rl2ac":
            kw = {"settings": {**cond.settings, **s}}
        else:
            kw = {"law_settings": {**cond.law_settings, law: {**cond.law_settings.get(law, {}), **s}}}
        out.append((dataclasses.replace(cond, name=GridPoint(cond.name, coords).name, grid={}, **kw), index))
    return out


def grid_groups(groups, condition: str, mode: str) -> tuple[np.ndarray, dict]:
    """The groups of grid condition `condition` in `mode`: an object array [len(axis 0), ...] of
    Groups (None at a point that did not run), and the grid {axis: values}."""
    mine = [g for g in groups if g.grid_condition is not None and g.grid_condition.name == condition
            and g.mode == mode]
    if not mine:
        raise KeyError(f"no grid condition {condition!r} ran mode {mode!r}")
    grids = [g.grid_condition for g in mine]
    if any(c is not grids[0] for c in grids):
        raise ValueError(f"two grid conditions named {condition!r} ran mode {mode!r}")
    axes = dict(grids[0].grid)
    cells = np.empty(tuple(len(v) for v in axes.values()), dtype=object)
    for g in mine:
        cells[g.grid_index] = g
    return cells, axes


def grid_metrics(groups, condition: str, mode: str, metric: str) -> tuple[np.ndarray, dict]:
    """A metric of grid condition `condition` in `mode` at every point of its grid: the mean over
    the point's robots of per_robot[metric] (the row's value in results.json; "fall_rate" is the
    mean of "fell"), [len(axis 0), len(axis 1), ...] (NaN at a point that did not run), and the
    grid {axis: values}."""
    cells, axes = grid_groups(groups, condition, mode)
    values = np.full(cells.shape, np.nan)
    for index, g in np.ndenumerate(cells):
        if g is not None:
            values[index] = _mean(g, metric)
    return values, axes


def _mean(g, metric: str) -> float:
    """A group's mean of a metric over its robots, reduced as sweeps.summary_row reduces it."""
    if metric == "fall_rate":
        return float(g.per_robot["fell"].mean())
    return float(np.asarray(g.per_robot[metric], np.float64).mean())
