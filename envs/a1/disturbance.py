"""Disturbances as data: one pytree per robot, covering Sections VI-VII.

A sweep is a batch of these (`stack`). Model-level parts (the payload) change the mjx.Model
(`batch_model`, the (model, in_axes) pattern); step-level parts (joint torques, friction, motor
strength, a push) are read by the env's step from `state.info["disturbance"]`.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.a1 import constants as c
from envs.a1 import model as a1_model


@struct.dataclass
class Disturbance:
    payload_mass: jax.Array  # [] kg, a point mass on the trunk (Sections VI-A, VII-A)
    payload_offset: jax.Array  # [3] m, its position in the trunk frame from the trunk origin
    joint_torque: jax.Array  # [12] Nm, constant external torque on joints (Section VI-B)
    joint_friction: jax.Array  # [12] Nm, extra Coulomb friction (Section VII-B sim-to-real gap)
    joint_damping: jax.Array  # [12] Nm s/rad, extra viscous friction
    motor_strength: jax.Array  # [12] multiplier on delivered torque (1 = nominal)
    push_force: jax.Array  # [3] N, constant world-frame force on the trunk (d_t of Section V-A)
    # [] s: the step-level parts (joint torque, friction, damping, motor strength, push) act from
    # this time on, so they can hit a robot that is already walking; 0: from the reset. The
    # payload is part of the model and is always on from the reset.
    onset: jax.Array = 0.0


def none() -> Disturbance:
    z = jnp.zeros((12,), jnp.float32)
    return Disturbance(
        payload_mass=jnp.float32(0.0),
        payload_offset=jnp.zeros((3,), jnp.float32),
        joint_torque=z,
        joint_friction=z,
        joint_damping=z,
        motor_strength=jnp.ones((12,), jnp.float32),
        push_force=jnp.zeros((3,), jnp.float32),
        onset=jnp.float32(0.0),
    )


def payload(mass: float, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> Disturbance:
    """A payload of `mass` kg at `offset` (trunk frame). Heavy load: payload(19.0) (Fig. 6-8);
    the 3 kg dumbbell 0.3 m right of the base: payload(3.0, (0, -0.3, 0)) (Fig. 15-18)."""
    return none().replace(payload_mass=jnp.float32(mass), payload_offset=jnp.asarray(offset, jnp.float32))


# Section VI-B: "an additional torque disturbance [-10.3, 4.82, 5.88] (Nm) to the RF leg".
RF_LEG_TORQUE = (-10.3, 4.82, 5.88)


def _onset(onset: float) -> jax.Array:
    if not onset >= 0.0:
        raise ValueError(f"onset={onset!r}: must be >= 0 s (0: from the reset)")
    return jnp.float32(onset)


def leg_torque(leg: str = "FR", torque: Sequence[float] = RF_LEG_TORQUE, onset: float = 0.0) -> Disturbance:
    """Constant torques on one leg's (hip, thigh, calf), from `onset` s on. The paper's RF leg is our FR."""
    if leg not in c.LEG_NAMES:
        raise ValueError(f"leg={leg!r}: must be one of {c.LEG_NAMES}")
    i = c.LEG_NAMES.index(leg)
    tau = np.zeros(12, np.float32)
    tau[3 * i : 3 * i + 3] = torque
    return none().replace(joint_torque=jnp.asarray(tau), onset=_onset(onset))


def sim_to_real(friction: float = 0.5, damping: float = 0.05, strength: float = 0.85,
                onset: float = 0.0) -> Disturbance:
    """A sim-to-real gap beyond Table II: extra joint friction and weaker motors (Section VII-B)."""
    return none().replace(
        joint_friction=jnp.full((12,), friction, jnp.float32),
        joint_damping=jnp.full((12,), damping, jnp.float32),
        motor_strength=jnp.full((12,), strength, jnp.float32),
        onset=_onset(onset),
    )


def push(force: Sequence[float], onset: float = 0.0) -> Disturbance:
    return none().replace(push_force=jnp.asarray(force, jnp.float32), onset=_onset(onset))


def active(dist: Disturbance, t: jax.Array) -> Disturbance:
    """The disturbance as it acts at time t (s since the reset): its step-level parts are those of
    none() before dist.onset. Works on one robot's pytree or a batch (t broadcast like onset)."""
    on = jnp.asarray(t >= dist.onset, jnp.float32)
    off = none()
    return dist.replace(
        joint_torque=dist.joint_torque * on[..., None],
        joint_friction=dist.joint_friction * on[..., None],
        joint_damping=dist.joint_damping * on[..., None],
        motor_strength=on[..., None] * dist.motor_strength + (1.0 - on[..., None]) * off.motor_strength,
        push_force=dist.push_force * on[..., None],
    )


def stack(items: Sequence[Disturbance]) -> Disturbance:
    """A batch [B] of disturbances.

    A sweep's rows share a few Disturbance objects (one per condition) among thousands of robots,
    so the distinct objects are stacked, and each robot gathers its own: one small concatenate
    and one gather per leaf, where stacking every row's leaves took 120 s for 5376 rows on a
    2-core CPU (a concatenate of 5376 operands per leaf; benchmarks/sweep_setup.py)."""
    if not items:
        raise ValueError("stack: no disturbances")
    first: dict[int, int] = {}  # id(object) -> its index among the distinct ones
    distinct, index = [], []
    for d in items:
        if id(d) not in first:
            first[id(d)] = len(distinct)
            distinct.append(d)
        index.append(first[id(d)])
    idx = np.asarray(index, np.int32)
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs)[idx], *distinct)


def batch_model(mjx_model, dist: Disturbance):
    """(model, in_axes) with each robot's payload applied (dist batched [B])."""
    return a1_model.payload_batch(mjx_model, dist.payload_mass, dist.payload_offset)
