"""Domain randomization, exactly Table II of the paper (and DreamWaQ).

| parameter | range | where |
|---|---|---|
| payload | [-1, 2] kg | mjx.Model: trunk body_mass / ipos / inertia (`randomize_model`) |
| centre-of-mass shift | [-0.05, 0.05] m per axis | mjx.Model: trunk body_ipos |
| friction coefficient | [0.2, 1.25] | mjx.Model: geom_friction[:, 0] (sliding) of every geom |
| Kp factor, Kd factor | [0.9, 1.1] | per robot, per episode (`sample_actuator`, state.info) |
| motor strength factor | [0.9, 1.1] per joint | per robot, per episode (`sample_actuator`) |

Model fields are batched with the (model, in_axes) pattern: only the randomized fields carry a
leading robot axis, and the env step is `jax.vmap(step, in_axes=(in_axes, 0, 0))`.
MuJoCo combines two geoms' friction by taking the larger one, so every geom (feet and floor)
gets the robot's sample.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.a1 import actuator
from envs.a1 import model as a1_model

# Table II.
PAYLOAD_RANGE = (-1.0, 2.0)  # kg
KP_FACTOR_RANGE = (0.9, 1.1)
KD_FACTOR_RANGE = (0.9, 1.1)
MOTOR_STRENGTH_RANGE = (0.9, 1.1)
COM_SHIFT_RANGE = (-0.05, 0.05)  # m
FRICTION_RANGE = (0.2, 1.25)

MODEL_FIELDS = a1_model.PAYLOAD_FIELDS + ("geom_friction",)


def _uniform(key, shape, lo_hi):
    return jax.random.uniform(key, shape, minval=lo_hi[0], maxval=lo_hi[1])


@jax.jit
def _randomize(mjx_model, keys):
    def one(key):
        k_mass, k_com, k_fric = jax.random.split(key, 3)
        m = a1_model.add_payload(mjx_model, _uniform(k_mass, (), PAYLOAD_RANGE), jnp.zeros(3))
        m = a1_model.shift_com(m, _uniform(k_com, (3,), COM_SHIFT_RANGE))
        mu = _uniform(k_fric, (), FRICTION_RANGE)
        return m.replace(geom_friction=m.geom_friction.at[:, 0].set(mu))

    return jax.vmap(one, out_axes=a1_model.model_in_axes(mjx_model, MODEL_FIELDS))(keys)


def randomize_model(mjx_model, keys):
    """Table II model fields for a batch of robots: keys [B, 2] -> (model, in_axes)."""
    return _randomize(mjx_model, keys), a1_model.model_in_axes(mjx_model, MODEL_FIELDS)


def sample_actuator(key, num_joints: int = 12) -> actuator.ActuatorParams:
    """Table II's Kp, Kd and motor-strength factors for one robot."""
    k1, k2, k3 = jax.random.split(key, 3)
    return actuator.ActuatorParams(
        kp_factor=_uniform(k1, (), KP_FACTOR_RANGE),
        kd_factor=_uniform(k2, (), KD_FACTOR_RANGE),
        motor_strength=_uniform(k3, (num_joints,), MOTOR_STRENGTH_RANGE),
    )
