"""Foot-ground contacts decoded from MJX's internals: forces, Jacobians and the contact torque J^T F.

The paper's Eq. (3) writes the stance dynamics with "- J^T F"; Section IV compares the PD error
torque with that term (eval/mechanism.py). For every foot-ground contact c, f_c is the force the
ground exerts on the foot (world frame), decoded from `efc_force` with MJX's own
`support.contact_force` (as model.foot_contact_forces), and J_c [3, 12] is the translational
Jacobian of the contact point (the contact `pos`, on the foot sphere's surface) as a point of the
foot body w.r.t. the 12 joint velocities (`support.jac`, the columns qvel[6:18]). The kinematic
tree makes J_c zero outside the foot's own leg. The contact torque is

    tau_m = - sum_c J_c^T f_c   [12],

the joint torque the motors must produce to hold the contact forces: MuJoCo's joint rows read
M q'' + bias = tau_motor + sum_c J_c^T f_c, so in static stance Kp (a - q) - Kd q' = bias + tau_m.
With only the feet touching and no joint limit active, sum_c J_c^T f_c is qfrc_constraint[6:18]
(tests/test_contact.py checks both against MuJoCo C). Knee-sphere contacts are in the contact
list but carry no force here: they are not part of the feet's J^T F.

Everything is jittable and vmappable; `ids` (model.A1Ids) is closed over, not traced.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
from mujoco import mjx
from mujoco.mjx._src import support as mjx_support

from envs.a1 import model as a1_model


def foot_of_contacts(mjx_model: mjx.Model, data: mjx.Data, ids: a1_model.A1Ids):
    """(match [4, ncon]: contact c is foot k - ground; sign [ncon]: +1 where the foot is geom2,
    the geom MuJoCo's contact force acts on; body [ncon]: the foot's body)."""
    con = data._impl.contact
    feet = jnp.asarray(ids.foot_geoms)
    g1, g2 = con.geom[:, 0], con.geom[:, 1]
    ground = (g1 == ids.floor_geom) | (g2 == ids.floor_geom)
    match = ((g1[None] == feet[:, None]) | (g2[None] == feet[:, None])) & ground[None]  # [4, ncon]
    foot_is_2 = (g2[:, None] == feet[None]).any(-1)
    sign = jnp.where(foot_is_2, 1.0, -1.0)
    body = jnp.asarray(mjx_model.geom_bodyid)[jnp.where(foot_is_2, g2, g1)]
    return match, sign, body


def contact_terms(mjx_model: mjx.Model, data: mjx.Data, ids: Optional[a1_model.A1Ids] = None):
    """(force [ncon, 3] on the foot, world, 0 for non-foot contacts; J [ncon, 3, 12] of the contact
    point on the foot body w.r.t. the 12 joint dofs; match [4, ncon] foot-ground)."""
    ids = ids or a1_model.default_ids()
    con = data._impl.contact
    ncon = con.dist.shape[0]
    match, sign, body = foot_of_contacts(mjx_model, data, ids)
    on_geom2 = jnp.stack([mjx_support.contact_force(mjx_model, data, i, to_world_frame=True)[:3] for i in range(ncon)])
    force = on_geom2 * (sign * match.any(0))[:, None]
    jacp = jax.vmap(lambda p, b: mjx_support.jac(mjx_model, data, p, b)[0])(con.pos, body)  # [ncon, nv, 3]
    jac = jnp.swapaxes(jacp[:, jnp.asarray(ids.qvel_adr), :], 1, 2)  # [ncon, 3, 12]
    return force, jac, match


def contact_torque(mjx_model: mjx.Model, data: mjx.Data, ids: Optional[a1_model.A1Ids] = None):
    """(F [4, 3], tau_m [12]): the ground's force on each foot (world, N) and the contact torque
    tau_m = - sum_c J_c^T f_c (Nm) of the module doc."""
    force, jac, match = contact_terms(mjx_model, data, ids)
    feet = match.astype(force.dtype) @ force  # [4, 3]
    tau_m = -jnp.einsum("cxj,cx->j", jac, force)
    return feet, tau_m
