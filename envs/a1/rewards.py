"""The reward of Table I, term by term (paper Section V-A; DreamWaQ's terms).

Each term is a small function of the state; `WEIGHTS` holds Table I's weights. The env logs
every weighted term as `reward/<name>` and sums them. As legged_gym does, every weight is
multiplied by the policy step dt = 0.02 s, so a term's contribution per second of walking is its
weight times its value (`reward = dt * sum_i w_i r_i`).

Readings of Table I where it is terse (documented choices):
- orientation |g|^2 uses the x, y components of projected gravity (its norm is always 1);
- joint power |tau||qd| is sum_j |tau_j qd_j|, with the delivered torque of the last substep;
- joint accelerations use (qd_t - qd_{t-1}) / dt over the policy step;
- foot clearance sums over feet (p_des - p_z,k)^2 * |v_xy,k|, p_z the foot sphere's lowest point
  above the ground, p_des = EnvConfig.foot_clearance_target;
- power distribution var(tau . qd)^2 is read as the variance over the 12 joints of tau_j qd_j
  (as public DreamWaQ-style code computes it); the literal fourth power would outweigh every
  other term by orders of magnitude at walking powers.
"""

from __future__ import annotations

import jax.numpy as jnp

# Table I weights.
WEIGHTS = {
    "tracking_lin_vel": 1.0,
    "tracking_ang_vel": 0.5,
    "lin_vel_z": -2.0,
    "ang_vel_xy": -0.05,
    "orientation": -0.2,
    "dof_acc": -2.5e-7,
    "joint_power": -2e-5,
    "base_height": -1.0,
    "foot_clearance": -0.01,
    "action_rate": -0.01,
    "action_smoothness": -0.01,
    "power_distribution": -1e-5,
}
TRACKING_SIGMA = 0.25  # Table I: exp(-|err|^2 / 0.25)


def tracking_lin_vel(v_xy, cmd_xy):
    return jnp.exp(-jnp.sum(jnp.square(v_xy - cmd_xy)) / TRACKING_SIGMA)


def tracking_ang_vel(w_z, cmd_w_z):
    return jnp.exp(-jnp.square(w_z - cmd_w_z) / TRACKING_SIGMA)


def lin_vel_z(v_z):
    return jnp.square(v_z)


def ang_vel_xy(w_xy):
    return jnp.sum(jnp.square(w_xy))


def orientation(gravity_xy):
    return jnp.sum(jnp.square(gravity_xy))


def dof_acc(qdd):
    return jnp.sum(jnp.square(qdd))


def joint_power(tau, qd):
    return jnp.sum(jnp.abs(tau * qd))


def base_height(h, h_des):
    return jnp.square(h - h_des)


def foot_clearance(foot_z, foot_v_xy, target):
    """foot_z [4] height above ground, foot_v_xy [4, 2]."""
    return jnp.sum(jnp.square(target - foot_z) * jnp.linalg.norm(foot_v_xy, axis=-1))


def action_rate(a, a_prev):
    return jnp.sum(jnp.square(a - a_prev))


def action_smoothness(a, a_prev, a_prev2):
    return jnp.sum(jnp.square(a - 2.0 * a_prev + a_prev2))


def power_distribution(tau, qd):
    return jnp.var(tau * qd)
