"""Groups as sweeps.run returns them, with made-up per-robot metrics, for the reports' and
grid_axes' tests (no simulation): each grid condition's points know their grid and index."""

import numpy as np

from eval import grid_axes, sweeps


def made_up_group(cond, mode, tracking_error, fell=None, grid_condition=None, grid_index=()):
    """One group of len(tracking_error) robots: v_x = 0.5 - the error, the falls `fell` (none if None)."""
    err = np.asarray(tracking_error, np.float64)
    R = err.size
    per_robot = dict(mean_vx=0.5 - err, mean_vy=np.zeros(R), tracking_error=err,
                     fell=np.zeros(R) if fell is None else np.asarray(fell, np.float64),
                     time_to_fall=np.full(R, np.inf), diverged=np.zeros(R), lateral_deviation=np.zeros(R),
                     height_gain=np.zeros(R), max_height_gain=np.zeros(R), yaw_drift=np.zeros(R),
                     gait_frequency=np.zeros((R, 4)), joint_amplitude=np.zeros((R, 12)))
    return sweeps.Group(cond, mode, per_robot, {}, {}, np.zeros((1, R, 2)), grid_condition, grid_index)


def made_up_groups(conds, seed, robots=2):
    """A group per (point, mode) of `conds`, in sweeps.run's order, random tracking errors and falls."""
    rng = np.random.default_rng(seed)
    out = []
    for c in conds:
        for p, index in grid_axes.points(c):
            for mode in p.modes:
                out.append(made_up_group(p, mode, rng.uniform(0.1, 0.5, robots), rng.uniform(size=robots) < 0.2,
                                         c if c.grid else None, index))
    return out
