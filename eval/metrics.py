"""Metrics of a rollout (numpy, per robot) and their statistics over robots.

Conventions: the first `warmup` seconds are skipped (start-up transient); after a robot falls
its velocity counts as 0 (it no longer walks) and its tracking error as the full command.
"""

from __future__ import annotations

import numpy as np

# Two-sided 95% Student-t quantiles t_{0.975, dof}, dof = 1..30; above 30 the normal 1.96.
_T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def t975(dof: int) -> float:
    return _T975[dof - 1] if 1 <= dof <= 30 else 1.96


def mean_ci95(x) -> tuple[float, tuple[float, float]]:
    """Mean and the 95% confidence interval of the mean (Student t); one sample: (x, (x, x))."""
    x = np.asarray(x, np.float64)
    m = float(x.mean())
    if x.size < 2:
        return m, (m, m)
    h = t975(x.size - 1) * float(x.std(ddof=1)) / np.sqrt(x.size)
    return m, (m - h, m + h)


def _window(alive, dt, warmup):
    t0 = int(round(warmup / dt))
    return alive[t0:], t0


def mean_velocity(v, alive, dt, warmup=1.0):
    """Per robot mean of v [T, B] after warmup, with 0 after a fall -> [B]."""
    a, t0 = _window(alive, dt, warmup)
    return (v[t0:] * a).mean(0)


def tracking_error(v_xy, cmd_xy, alive, dt, warmup=1.0):
    """Per robot mean |v_xy - cmd_xy| after warmup -> [B]; after a fall |cmd_xy|."""
    a, t0 = _window(alive, dt, warmup)
    err = np.linalg.norm(v_xy[t0:] - cmd_xy[None], axis=-1)
    full = np.linalg.norm(np.broadcast_to(cmd_xy, err.shape + (2,)), axis=-1)
    return (err * a + full * (1 - a)).mean(0)


def fell(alive) -> np.ndarray:
    """[B] 1 if the robot fell at any time."""
    return 1.0 - alive[-1]


def time_to_fall(alive, dt) -> np.ndarray:
    """[B] seconds until the first fall, inf for robots that never fell."""
    T = alive.shape[0]
    first = np.where(alive.min(0) < 1, np.argmin(alive, axis=0), T)
    return np.where(first < T, (first + 1) * dt, np.inf)


def path_in_start_frame(pos, yaw):
    """Base path [T, B, 2] in the frame of the initial heading and position (Fig. 15)."""
    p = pos[..., :2] - pos[:1, :, :2]
    c, s = np.cos(yaw[0]), np.sin(yaw[0])
    return np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1]], axis=-1)


def gait_frequency(contact, dt) -> np.ndarray:
    """Touch-downs per second of each foot, contact [T, B, 4] -> [B, 4] (Fig. 18a)."""
    td = (np.diff(contact, axis=0) > 0.5).sum(0)
    return td / (contact.shape[0] * dt)


def joint_amplitude(q) -> np.ndarray:
    """max - min of each joint angle over the window, q [T, B, 12] -> [B, 12] (Fig. 18b)."""
    return q.max(0) - q.min(0)


def max_height_gain(z, alive) -> np.ndarray:
    """Highest base height reached above the start up to the first fall (the step `height_gain`
    reads), z [T, B] -> [B]: a robot that climbs a flight and walks on past its rim keeps it."""
    up = np.concatenate([np.ones_like(alive[:1]), np.cumprod(alive, axis=0)[:-1]]) > 0  # [T, B]
    return np.where(up, z - z[:1], -np.inf).max(0).clip(min=0.0)


def height_gain(z, alive) -> np.ndarray:
    """Base height gained before the first fall, z [T, B] -> [B] (stairs, Fig. 9)."""
    last = np.where(alive.min(0) < 1, np.argmin(alive, axis=0), z.shape[0] - 1)
    return z[last, np.arange(z.shape[1])] - z[0]
