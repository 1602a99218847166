"""Unitree A1 model helpers: loading, indices, payload / CoM changes, base state, feet.

Small pure functions over `mujoco.MjModel` / `mjx.Model` / `mjx.Data` (MJX JAX backend,
mujoco-mjx 3.17). Everything taking an `mjx.Model` or `mjx.Data` is jittable and vmappable.

Notes for the env (measured on this model, mujoco 4.0.1 / mujoco-mjx 3.17):
- Sensors gyro, velocimeter and framequat are computed by MJX in `mjx.forward`/`mjx.step`;
  `base_state` reads them from `data.sensordata`. Like MuJoCo C, `mjx.step` runs `forward`
  (kinematics, sensors, collision) before integrating, so after a step `sensordata`, `xpos`,
  `geom_xpos` and the contacts describe the state *before* the step, i.e. they lag `qpos`/`qvel`
  by one 1 ms substep (negligible for a 20-substep policy step; call `mjx.forward` after a reset).
- Contacts live in `data._impl.contact` (`dist` [ncon], `geom` [ncon, 2]); with only four
  sphere-plane pairs enabled, ncon = 4 always (static shapes), one per foot, whether touching or
  not. Contact forces come from `efc_force` via `mujoco.mjx._src.support.contact_force`.
"""

import functools
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import support as mjx_support

from envs.a1 import constants as c

# A foot counts as touching when its contact distance (negative: penetration) is below this, m.
# Standing penetration is about 1.5 mm; a 1 mm positive band also catches touchdown/lift-off.
CONTACT_DIST_THRESHOLD = 1e-3


def load_mj_model(path: Optional[str] = None) -> mujoco.MjModel:
    """Compiles the A1 MJCF (envs/a1/xmls/a1.xml by default) with MuJoCo C."""
    return mujoco.MjModel.from_xml_path(str(path or c.xml_path()))


def load_mjx_model(mj_model: Optional[mujoco.MjModel] = None) -> mjx.Model:
    """Puts the A1 model on the JAX device (MJX JAX backend)."""
    return mjx.put_model(mj_model if mj_model is not None else load_mj_model(), impl="jax")


class A1Ids(NamedTuple):
    """Static indices into the A1 model (numpy / Python ints).

    Close over it (or use the default); do not pass it as a jit argument, which would trace it.
    """

    trunk_body: int
    calf_bodies: np.ndarray  # [4] FR, FL, RR, RL; body origin = knee joint
    foot_bodies: np.ndarray  # [4]
    foot_geoms: np.ndarray  # [4]
    knee_geoms: np.ndarray  # [4] knee collision spheres
    floor_geom: int
    imu_site: int
    qpos_adr: np.ndarray  # [12] = 7..18, joint order of constants.JOINT_NAMES
    qvel_adr: np.ndarray  # [12] = 6..17
    actuator_ids: np.ndarray  # [12] = 0..11, same order as the joints
    gyro_adr: int  # sensordata[gyro_adr : gyro_adr + 3]
    linvel_adr: int  # sensordata[linvel_adr : linvel_adr + 3]
    quat_adr: int  # sensordata[quat_adr : quat_adr + 4]


def model_ids(mj_model: mujoco.MjModel) -> A1Ids:
    """Looks up the indices the env needs by name (constants.py)."""

    def oid(kind, name):
        i = mujoco.mj_name2id(mj_model, kind, name)
        if i < 0:
            raise KeyError(f"{name} not in the A1 model")
        return i

    body = lambda n: oid(mujoco.mjtObj.mjOBJ_BODY, n)
    geom = lambda n: oid(mujoco.mjtObj.mjOBJ_GEOM, n)
    jnt = [oid(mujoco.mjtObj.mjOBJ_JOINT, n) for n in c.JOINT_NAMES]
    sens = lambda n: int(mj_model.sensor_adr[oid(mujoco.mjtObj.mjOBJ_SENSOR, n)])
    act = np.array([oid(mujoco.mjtObj.mjOBJ_ACTUATOR, n.removesuffix("_joint")) for n in c.JOINT_NAMES])
    if not np.array_equal(mj_model.actuator_trnid[act, 0], jnt):
        raise ValueError("actuators do not drive the joints in JOINT_NAMES order")
    return A1Ids(
        trunk_body=body(c.TRUNK_BODY),
        calf_bodies=np.array([body(n) for n in c.CALF_BODIES]),
        foot_bodies=np.array([body(n) for n in c.FOOT_GEOMS]),  # foot bodies share the geom names
        foot_geoms=np.array([geom(n) for n in c.FOOT_GEOMS]),
        knee_geoms=np.array([geom(n) for n in c.KNEE_GEOMS]),
        floor_geom=geom(c.FLOOR_GEOM),
        imu_site=oid(mujoco.mjtObj.mjOBJ_SITE, c.IMU_SITE),
        qpos_adr=np.array(mj_model.jnt_qposadr[jnt]),
        qvel_adr=np.array(mj_model.jnt_dofadr[jnt]),
        actuator_ids=act,
        gyro_adr=sens("gyro"),
        linvel_adr=sens("local_linvel"),
        quat_adr=sens("orientation"),
    )


@functools.lru_cache(maxsize=1)
def default_ids() -> A1Ids:
    """Indices of the shipped A1 MJCF (compiled once, cached)."""
    return model_ids(load_mj_model())


# ----------------------------------------------------------------------------------------------
# Payload and centre-of-mass shift (Table II), on the trunk's inertial fields.


def _quat_to_mat(q: jax.Array) -> jax.Array:
    """Unit quaternion (w, x, y, z) [4] -> rotation matrix [3, 3]."""
    w, x, y, z = q
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _mat_to_quat(r: jax.Array) -> jax.Array:
    """Rotation matrix [3, 3] -> unit quaternion (w, x, y, z) [4] (Shepperd's method)."""
    t = jnp.array([
        1 + r[0, 0] + r[1, 1] + r[2, 2],
        1 + r[0, 0] - r[1, 1] - r[2, 2],
        1 - r[0, 0] + r[1, 1] - r[2, 2],
        1 - r[0, 0] - r[1, 1] + r[2, 2],
    ])
    cands = jnp.array([
        [t[0], r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]],
        [r[2, 1] - r[1, 2], t[1], r[0, 1] + r[1, 0], r[0, 2] + r[2, 0]],
        [r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], t[2], r[1, 2] + r[2, 1]],
        [r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], t[3]],
    ])
    k = jnp.argmax(t)
    q = cands[k] * 0.5 / jnp.sqrt(jnp.maximum(t[k], 1e-12))
    q = q * jnp.where(q[0] < 0, -1.0, 1.0)
    return q / jnp.linalg.norm(q)


def body_inertia_matrix(mjx_model: mjx.Model, body: int) -> jax.Array:
    """Full inertia tensor [3, 3] of `body` about its CoM, in the body frame.

    MuJoCo stores principal moments `body_inertia` [3] in the frame `body_iquat`:
    I = R diag(body_inertia) R^T with R = quat_to_mat(body_iquat).
    """
    r = _quat_to_mat(mjx_model.body_iquat[body])
    return r @ jnp.diag(mjx_model.body_inertia[body]) @ r.T


def _set_inertial(mjx_model: mjx.Model, body: int, mass, com, inertia) -> mjx.Model:
    """Writes mass, CoM [3] and full inertia [3, 3] (about the CoM, body frame) into `body`.

    The full tensor is diagonalised (jnp.linalg.eigh) into principal moments and their frame, as
    MuJoCo's compiler does for <inertial fullinertia>. Eigenvalues are floored at 1e-9 so that a
    negative payload cannot make the mass matrix indefinite.
    """
    moments, axes = jnp.linalg.eigh(0.5 * (inertia + inertia.T))
    axes = axes.at[:, 2].multiply(jnp.sign(jnp.linalg.det(axes)))  # proper rotation
    dmass = mass - mjx_model.body_mass[body]
    return mjx_model.replace(
        body_mass=mjx_model.body_mass.at[body].set(mass),
        body_ipos=mjx_model.body_ipos.at[body].set(com),
        body_inertia=mjx_model.body_inertia.at[body].set(jnp.maximum(moments, 1e-9)),
        body_iquat=mjx_model.body_iquat.at[body].set(_mat_to_quat(axes)),
        # world (0) and trunk subtrees; MJX reads body_subtreemass only for subtree sensors.
        body_subtreemass=mjx_model.body_subtreemass.at[jnp.array([0, body])].add(dmass),
    )


def add_payload(mjx_model: mjx.Model, mass: jax.Array, offset: jax.Array) -> mjx.Model:
    """Adds a point mass to the trunk (Table II "Payload"; Section VI's heavy loads).

    Args:
      mjx_model: the A1 model.
      mass: [] payload in kg; negative removes mass (Table II's -1 kg). Trunk mass + payload must
        stay positive (the trunk is 4.713 kg; the caller must keep payloads above about -4 kg).
      offset: [3] payload position in the trunk frame, m (relative to the trunk origin, not its CoM).

    Returns:
      the model with the trunk's body_mass, body_ipos (combined CoM), body_inertia and body_iquat
      (combined tensor about the new CoM) and body_subtreemass updated; nothing else changes.

    Inertia: the trunk's full tensor is rebuilt in the trunk frame from its principal moments and
    body_iquat (so the URDF's off-diagonal terms are kept), the parallel-axis theorem moves it and
    the point mass (no inertia of its own) to the combined CoM c1,
      I1 = I0 + m0 (|d0|^2 E - d0 d0^T) + m (|dp|^2 E - dp dp^T),  d0 = c0 - c1, dp = offset - c1,
    and the result (with its new off-diagonal terms) is diagonalised again into body_inertia /
    body_iquat.

    Derived constants (MuJoCo issue 1607): body_invweight0 / dof_invweight0 (constraint
    regularisation in MJX) are left at the unloaded values. Measured on this model, standing
    with a 10 kg payload, the stale values change qacc by at most 0.009 (|qacc| up to 36) against
    MuJoCo C after mj_setConst, i.e. ~2.5e-4 relative (19 kg: 0.006); see tests/test_a1_model.py.

    jit- and vmap-able: `jax.vmap(add_payload, in_axes=(None, 0, 0))`; see `payload_batch`.
    """
    b = default_ids().trunk_body
    m0, c0 = mjx_model.body_mass[b], mjx_model.body_ipos[b]
    i0 = body_inertia_matrix(mjx_model, b)
    m1 = m0 + mass
    c1 = (m0 * c0 + mass * offset) / m1

    def steiner(m, d):
        return m * (jnp.dot(d, d) * jnp.eye(3) - jnp.outer(d, d))

    i1 = i0 + steiner(m0, c0 - c1) + steiner(mass, offset - c1)
    return _set_inertial(mjx_model, b, m1, c1, i1)


def shift_com(mjx_model: mjx.Model, delta: jax.Array) -> mjx.Model:
    """Shifts the trunk's CoM by `delta` [3] (trunk frame, m) (Table II "Center of mass shift").

    Mass and the inertia tensor about the CoM are kept (as legged_gym-style CoM randomisation
    does); only body_ipos changes. jit- and vmap-able like `add_payload`.
    """
    b = default_ids().trunk_body
    return mjx_model.replace(body_ipos=mjx_model.body_ipos.at[b].add(delta))


# Fields that add_payload / shift_com change; batch exactly these.
PAYLOAD_FIELDS = ("body_mass", "body_ipos", "body_inertia", "body_iquat", "body_subtreemass")


def model_in_axes(mjx_model: mjx.Model, fields=PAYLOAD_FIELDS) -> mjx.Model:
    """An in_axes/out_axes pytree for `mjx_model`: 0 for `fields`, None for everything else."""
    axes = jax.tree_util.tree_map(lambda _: None, mjx_model)
    return axes.replace(**{f: 0 for f in fields})


@jax.jit
def _payload_batch(mjx_model, mass, offset, com_shift):
    one = lambda m, mass_i, offset_i, shift_i: shift_com(add_payload(m, mass_i, offset_i), shift_i)
    return jax.vmap(one, in_axes=(None, 0, 0, 0), out_axes=model_in_axes(mjx_model))(
        mjx_model, mass, offset, com_shift)


def payload_batch(mjx_model: mjx.Model, mass: jax.Array, offset: jax.Array, com_shift=None):
    """Batched payload (and optional CoM shift) over robots, jitted (unjitted, the batched
    model update is dispatched op by op, which is slow on the CPU).

    Args:
      mass: [B] kg; offset: [B, 3] m; com_shift: optional [B, 3] m, applied after the payload.

    Returns:
      (model, in_axes): the model with only PAYLOAD_FIELDS batched ([B, ...]) and the matching
      in_axes pytree, for `jax.vmap(step, in_axes=(in_axes, 0, ...))`: only the batched fields carry a
      robot axis, the rest of the model is shared. Call this
      outside jit (in_axes must stay Python ints/None).
    """
    mass = jnp.asarray(mass, jnp.float32)
    offset = jnp.asarray(offset, jnp.float32)
    com_shift = jnp.zeros_like(offset) if com_shift is None else jnp.asarray(com_shift, jnp.float32)
    return _payload_batch(mjx_model, mass, offset, com_shift), model_in_axes(mjx_model)


# ----------------------------------------------------------------------------------------------
# Base state and feet.


class BaseState(NamedTuple):
    """Trunk state as the IMU sees it (all in the trunk frame except the quaternion)."""

    gyro: jax.Array  # [3] angular velocity, trunk frame, rad/s
    local_linvel: jax.Array  # [3] linear velocity of the trunk origin, trunk frame, m/s
    quat: jax.Array  # [4] (w, x, y, z) trunk orientation in the world
    projected_gravity: jax.Array  # [3] unit gravity direction in the trunk frame; [0,0,-1] upright


def quat_rotate_inv(quat: jax.Array, v: jax.Array) -> jax.Array:
    """R(quat)^T v: a world vector in the body frame, for a (w, x, y, z) unit quaternion [4], v [3].

    The one quaternion helper of the project (env observations, rewards, eval records).
    """
    w, xyz = quat[0], quat[1:]
    t = 2.0 * jnp.cross(xyz, v)
    return v - w * t + jnp.cross(xyz, t)


def yaw(quat: jax.Array) -> jax.Array:
    """Heading (rad) of (w, x, y, z) quaternions [..., 4] -> [...]."""
    w, x, y, z = jnp.moveaxis(quat, -1, 0)
    return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def projected_gravity(quat: jax.Array) -> jax.Array:
    """R(quat)^T [0, 0, -1]: the gravity direction in the body frame, [..., 4] -> [..., 3]."""
    w, x, y, z = jnp.moveaxis(quat, -1, 0)
    return -jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def base_state(mjx_model: mjx.Model, data: mjx.Data, ids: Optional[A1Ids] = None) -> BaseState:
    """Trunk IMU readings from `data.sensordata` (gyro, velocimeter, framequat at site "imu").

    Equal to [qvel[3:6], R^T qvel[0:3], qpos[3:7]] of the free joint at the time of the last
    `forward` (see the module note on the one-substep lag after `mjx.step`).
    """
    del mjx_model  # addresses are static; kept for a uniform signature
    ids = ids or default_ids()
    s = data.sensordata
    quat = s[ids.quat_adr:ids.quat_adr + 4]
    return BaseState(
        gyro=s[ids.gyro_adr:ids.gyro_adr + 3],
        local_linvel=s[ids.linvel_adr:ids.linvel_adr + 3],
        quat=quat,
        projected_gravity=projected_gravity(quat),
    )


def foot_positions(data: mjx.Data, ids: Optional[A1Ids] = None) -> jax.Array:
    """World positions of the four foot sphere centres, [4, 3] (FR, FL, RR, RL)."""
    ids = ids or default_ids()
    return data.geom_xpos[ids.foot_geoms]


def knee_positions(data: mjx.Data, ids: Optional[A1Ids] = None) -> jax.Array:
    """World positions of the four knee joints (calf body origins), [4, 3]."""
    ids = ids or default_ids()
    return data.xpos[ids.calf_bodies]


def _contact_match(data: mjx.Data, geoms: np.ndarray, floor_geom: int) -> jax.Array:
    """[len(geoms), ncon] bool: contact j is between geoms[i] and the floor."""
    geom = data._impl.contact.geom  # [ncon, 2]
    mine = jnp.asarray(geoms)[:, None, None]  # [G, 1, 1]
    is_mine = (geom[None] == mine).any(-1)
    is_floor = (geom == floor_geom).any(-1)[None]
    return is_mine & is_floor


def _foot_contact_match(data: mjx.Data, ids: A1Ids) -> jax.Array:
    """[4, ncon] bool: contact j is between foot i and the floor."""
    return _contact_match(data, ids.foot_geoms, ids.floor_geom)


def knee_contact(data: mjx.Data, threshold: float = CONTACT_DIST_THRESHOLD,
                 ids: Optional[A1Ids] = None) -> jax.Array:
    """Whether each knee sphere touches the ground, [4] float 0/1 (legged_gym's thigh/calf
    "collision" penalty counts these)."""
    ids = ids or default_ids()
    match = _contact_match(data, ids.knee_geoms, ids.floor_geom)
    return (match & (data._impl.contact.dist[None] < threshold)).any(-1).astype(jnp.float32)


def trunk_corners(data: mjx.Data, ids: Optional[A1Ids] = None) -> jax.Array:
    """World positions of the 8 corners of the trunk's collision box, [8, 3]."""
    ids = ids or default_ids()
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float32)
    local = jnp.asarray(signs * np.asarray(c.TRUNK_HALF_EXTENTS, np.float32))  # [8, 3]
    rot = data.xmat[ids.trunk_body]  # [3, 3] body -> world
    return data.xpos[ids.trunk_body] + local @ rot.T


def foot_contact(
    mjx_model: mjx.Model,
    data: mjx.Data,
    threshold: float = CONTACT_DIST_THRESHOLD,
    ids: Optional[A1Ids] = None,
) -> jax.Array:
    """Whether each foot touches the floor, [4] float 0/1 (FR, FL, RR, RL).

    From MJX's collision output `data._impl.contact`: foot i is in contact when its foot-floor
    contact has `dist` (signed distance, negative = penetration) below `threshold` (1 mm).
    Static shapes (ncon = 4), so it works under jit and vmap.
    """
    del mjx_model
    ids = ids or default_ids()
    match = _foot_contact_match(data, ids)
    touching = data._impl.contact.dist[None] < threshold
    return (match & touching).any(-1).astype(jnp.float32)


def foot_contact_forces(mjx_model: mjx.Model, data: mjx.Data, ids: Optional[A1Ids] = None) -> jax.Array:
    """Contact force the floor exerts on each foot, world frame, [4, 3] (N).

    Decoded from `efc_force` (pyramidal cone) with MJX's own `support.contact_force` per contact;
    MuJoCo's contact force acts on geom2 along the frame normal (geom1 -> geom2), so the sign is
    flipped where the foot is geom1. Zero for a foot off the ground.
    """
    ids = ids or default_ids()
    ncon = data._impl.contact.dist.shape[0]
    forces = jnp.stack(
        [mjx_support.contact_force(mjx_model, data, i, to_world_frame=True)[:3] for i in range(ncon)]
    )  # [ncon, 3], on geom2
    geom = data._impl.contact.geom
    match = _foot_contact_match(data, ids)  # [4, ncon]
    sign = jnp.where(geom[None, :, 1] == jnp.asarray(ids.foot_geoms)[:, None], 1.0, -1.0)  # [4, ncon]
    return jnp.einsum("fc,cx->fx", match * sign, forces)


def nominal_inertia(mj_model: mujoco.MjModel) -> np.ndarray:
    """J_n [12]: the joint-space mass matrix diagonal at the home pose (armature included), kg m^2,
    the nominal per-joint inertia of the disturbance observer (rl2ac_jax/dob.py)."""
    data = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, data, mj_model.key(c.HOME_KEYFRAME).id)
    mujoco.mj_forward(mj_model, data)
    full = np.zeros((mj_model.nv, mj_model.nv))
    if hasattr(data, "qM"):  # mujoco 3: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(mj_model, full, data.qM)
    else:  # mujoco 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(mj_model, data, full)
    return np.diag(full)[6:18].astype(np.float32)
