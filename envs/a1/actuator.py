"""The A1's actuator model: what torque a motor delivers for a commanded torque.

    tau_delivered = strength * clip(tau_cmd, +-limit) - friction * tanh(qd / v_s) - damping * qd

`strength` is Table II's motor-strength factor times a disturbance's; `friction` (Coulomb,
smoothed over v_s = 0.05 rad/s) and `damping` (viscous) are the sim-to-real gap of Section VII-B.

Measured torque (tau_r of Eq. 11): the torque delivered to the joint, i.e. tau_delivered above
(what a motor-current estimate after the gearbox sees). External joint torques of a disturbance
(leg_torque) are not in it unless EnvConfig.measured_torque_includes_external is set (then it
models an output-shaft torque sensor). With an ideal motor tau_delivered = clip(tau_cmd), so
the controller's eps (Eq. 11) is zero when its command is clipped at the same limit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

V_STRIBECK = 0.05  # rad/s: smoothing speed of the Coulomb friction's sign


@struct.dataclass
class ActuatorParams:
    """Per-robot actuator parameters (Table II factors), sampled at reset."""

    kp_factor: jax.Array  # [] Table II "Kp factor"
    kd_factor: jax.Array  # [] Table II "Kd factor"
    motor_strength: jax.Array  # [12] Table II "Motor strength factor"


def nominal(num_joints: int = 12) -> ActuatorParams:
    return ActuatorParams(jnp.float32(1.0), jnp.float32(1.0), jnp.ones((num_joints,), jnp.float32))


def deliver(tau_cmd, qd, strength, friction, damping, limit):
    """Torque delivered to each joint [12] for a command [12]; see the module docstring."""
    tau = strength * jnp.clip(tau_cmd, -limit, limit)
    return tau - friction * jnp.tanh(qd / V_STRIBECK) - damping * qd
