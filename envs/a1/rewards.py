"""The reward of Table I, term by term (paper Section V-A; DreamWaQ's terms), plus legged_gym's.

Each term is a small function of the step's quantities, named like its weight in
`RewardConfig` (Table I's weights and legged_gym's additions); `terms` finds each by that name and
calls it with the quantities its arguments name, which the env computes once per step. The env
logs every weighted term as `reward/<name>` and sums them. As legged_gym does, every weight is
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

import dataclasses
import inspect

import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """Weights of every term (Table I's and legged_gym's additions) and the total's clipping.

    Each weight field names its term: the function of that name below, whose arguments are
    quantities of the step (`terms`). A weight of 0 switches a term off; `tracking_sigma` is the
    tracking kernels' width. `only_positive` is legged_gym's only_positive_rewards: the per-step
    total is clipped at 0, so ending an episode early can never pay (with Table I alone the total
    is negative at the start of training, about -1.5 per second, and a fall then earns more than
    standing). A1Env takes `reward_<term>=w` / `reward_only_positive=b` / `reward_tracking_sigma=s`.
    """

    # Table I
    tracking_lin_vel: float = 1.0
    tracking_ang_vel: float = 0.5
    lin_vel_z: float = -2.0
    ang_vel_xy: float = -0.05
    orientation: float = -0.2
    dof_acc: float = -2.5e-7
    joint_power: float = -2e-5
    base_height: float = -1.0
    foot_clearance: float = -0.01
    action_rate: float = -0.01
    action_smoothness: float = -0.01
    power_distribution: float = -1e-5
    # What legged_gym (on which DreamWaQ and the paper build) has by default and Table I is silent
    # on (legged_gym/envs/base/legged_robot_config.py and a1/a1_config.py `rewards.scales`):
    feet_air_time: float = 1.0  # reward a step: sum (t_air - 0.5 s) at touch-down, if |cmd_xy| > 0.1
    collision: float = -1.0  # knees touching the ground (legged_gym: thigh / calf contacts)
    dof_pos_limits: float = -10.0  # joint angle beyond the soft limits (90 % of the URDF range)
    only_positive: bool = True
    # sigma of both tracking kernels exp(-|err|^2 / sigma), (m/s)^2 and (rad/s)^2; Table I's 0.25.
    # A smaller sigma pays more for the last few cm/s: at 0.25 a robot at 0.10 m/s under a 0.2
    # command keeps 96% of the tracking reward, at 0.05 only 82%.
    tracking_sigma: float = 0.25

    def __post_init__(self):
        if not self.tracking_sigma > 0:
            raise ValueError(f"reward tracking_sigma must be > 0 (got {self.tracking_sigma}); Table I's is 0.25")

    def weights(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in TERMS}

    @staticmethod
    def table_i() -> "RewardConfig":
        """The paper's Table I alone: legged_gym's additions off, no clipping."""
        return RewardConfig(**{k: 0.0 for k in EXTRA_WEIGHTS}, only_positive=False)


EXTRA_TERMS = ("feet_air_time", "collision", "dof_pos_limits")  # legged_gym's, not Table I's
TERMS = tuple(f.name for f in dataclasses.fields(RewardConfig) if f.type in ("float", float)
              and f.name != "tracking_sigma")
WEIGHTS = {k: getattr(RewardConfig, k) for k in TERMS if k not in EXTRA_TERMS}  # Table I's
EXTRA_WEIGHTS = {k: getattr(RewardConfig, k) for k in EXTRA_TERMS}
TRACKING_SIGMA = RewardConfig.tracking_sigma  # Table I: exp(-|err|^2 / 0.25)
FEET_AIR_TIME_TARGET = 0.5  # s, legged_gym
SOFT_DOF_POS_LIMIT = 0.9  # legged_gym rewards.soft_dof_pos_limit


def terms(config: RewardConfig, step: dict) -> dict:
    """Every term by name (TERMS order), unweighted: the function named like the weight, called
    with the quantities of `step` its arguments name (computed once per step by the env). A term
    whose weight is 0 is not computed; it reads 0."""
    out = {}
    for name in TERMS:
        if getattr(config, name) == 0:
            out[name] = jnp.float32(0.0)
            continue
        fn, args = _TERM_ARGS[name]
        out[name] = fn(**{arg: step[arg] for arg in args})
    return out


def total(weighted: dict, only_positive: bool):
    """The per-step reward from the weighted terms (already x dt)."""
    r = sum(weighted.values())
    return jnp.maximum(r, 0.0) if only_positive else r


def tracking_lin_vel(v_xy, cmd_xy, sigma=TRACKING_SIGMA):
    return jnp.exp(-jnp.sum(jnp.square(v_xy - cmd_xy)) / sigma)


def tracking_ang_vel(w_z, cmd_w_z, sigma=TRACKING_SIGMA):
    return jnp.exp(-jnp.square(w_z - cmd_w_z) / sigma)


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


def foot_clearance(foot_z, foot_v_xy, clearance_target):
    """foot_z [4] height above ground, foot_v_xy [4, 2]."""
    return jnp.sum(jnp.square(clearance_target - foot_z) * jnp.linalg.norm(foot_v_xy, axis=-1))


def action_rate(a, a_prev):
    return jnp.sum(jnp.square(a - a_prev))


def action_smoothness(a, a_prev, a_prev2):
    return jnp.sum(jnp.square(a - 2.0 * a_prev + a_prev2))


def power_distribution(tau, qd):
    return jnp.var(tau * qd)


# ---- legged_gym's additions -----------------------------------------------------------------

def feet_air_time(air_time, first_contact, cmd_xy):
    """sum_k (t_air,k - 0.5) over feet touching down this step [4], 0 for |cmd_xy| <= 0.1."""
    moving = jnp.linalg.norm(cmd_xy) > 0.1
    return jnp.sum((air_time - FEET_AIR_TIME_TARGET) * first_contact) * moving


def collision(knee_contact):
    """Number of knees touching the ground [4] -> []."""
    return jnp.sum(knee_contact)


def dof_pos_limits(q, lower, upper):
    """sum_j of how far q [12] is outside the soft limits [12] (rad)."""
    return jnp.sum(jnp.maximum(lower - q, 0.0) + jnp.maximum(q - upper, 0.0))


def soft_limits(lower, upper, fraction=SOFT_DOF_POS_LIMIT):
    """legged_gym's soft joint limits: the middle `fraction` of [lower, upper]."""
    mid, half = (lower + upper) / 2, (upper - lower) / 2 * fraction
    return mid - half, mid + half


# each term's function and the step quantities its arguments name, looked up once
_TERM_ARGS = {name: (globals()[name], tuple(inspect.signature(globals()[name]).parameters)) for name in TERMS}
