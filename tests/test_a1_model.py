"""Tests of the A1 MJCF and envs/a1/model.py (CPU; MJX functions jitted once per module)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs.a1 import constants as c
from envs.a1 import model as am


@pytest.fixture(scope="module")
def mj_model():
    return am.load_mj_model()


@pytest.fixture(scope="module")
def mjx_model(mj_model):
    return am.load_mjx_model(mj_model)


@pytest.fixture(scope="module")
def ids(mj_model):
    return am.model_ids(mj_model)


@pytest.fixture(scope="module")
def step():
    return jax.jit(mjx.step)


def _pd(q, qd):
    """PD toward Q_DEFAULT with the env's default gains (constants.KP / KD, EnvConfig's), clipped, [12]."""
    return np.clip(c.KP * (c.Q_DEFAULT - q) - c.KD * qd, -c.TORQUE_LIMIT, c.TORQUE_LIMIT)


@pytest.fixture(scope="module")
def standing(mj_model):
    """MuJoCo C: 2 s of PD from the home keyframe. Returns (MjData, trunk heights [2000], gz [2000])."""
    d = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, d, mj_model.key(c.HOME_KEYFRAME).id)
    z, gz = [], []
    for _ in range(2000):
        d.ctrl[:] = _pd(d.qpos[7:], d.qvel[6:])
        mujoco.mj_step(mj_model, d)
        z.append(d.qpos[2])
        gz.append(-d.xmat[1][8])  # projected gravity z = -R[2, 2]
    return d, np.array(z), np.array(gz)


# --- the MJCF -----------------------------------------------------------------------------------


def test_total_mass(mj_model):
    assert mj_model.body_mass.sum() == pytest.approx(12.45, rel=0.01)
    assert mj_model.body_mass.sum() == pytest.approx(c.MASS_TOTAL, abs=1e-9)


def test_body_masses(mj_model):
    mass = lambda n: mj_model.body(n).mass[0]
    assert mass("trunk") == pytest.approx(4.713)
    for leg in c.LEG_NAMES:
        assert mass(f"{leg}_hip") == pytest.approx(0.696)
        assert mass(f"{leg}_thigh") == pytest.approx(1.013)
        assert mass(f"{leg}_calf") == pytest.approx(0.166)
        assert mass(f"{leg}_foot") == pytest.approx(0.06)
    # URDF trunk CoM and full inertia survive the compiler's diagonalisation
    np.testing.assert_allclose(mj_model.body("trunk").ipos, [0.012731, 0.002186, 0.000515])
    i_trunk = np.asarray(am.body_inertia_matrix(am.load_mjx_model(mj_model), 1))
    urdf = np.array([[0.01683993, 8.3902e-05, 0.000597679],
                     [8.3902e-05, 0.056579028, 2.5134e-05],
                     [0.000597679, 2.5134e-05, 0.064713601]])
    np.testing.assert_allclose(i_trunk, urdf, atol=1e-8)


def test_geometry_and_ranges_in_radians(mj_model, ids):
    np.testing.assert_allclose(mj_model.body("FL_hip").pos, [0.183, 0.047, 0])
    np.testing.assert_allclose(mj_model.body("RR_hip").pos, [-0.183, -0.047, 0])
    np.testing.assert_allclose(mj_model.body("FR_thigh").pos, [0, -0.08505, 0])
    np.testing.assert_allclose(mj_model.body("RL_thigh").pos, [0, 0.08505, 0])
    np.testing.assert_allclose(mj_model.body("FR_calf").pos, [0, 0, -0.2])
    np.testing.assert_allclose(mj_model.body("FR_foot").pos, [0, 0, -0.2])
    np.testing.assert_allclose(mj_model.geom_size[ids.foot_geoms, 0], 0.02)
    # radians (degrees would compile 4.189 to 0.0731)
    jr = mj_model.jnt_range[1:]
    expected = np.array([c.HIP_RANGE, c.THIGH_RANGE, c.CALF_RANGE] * 4)
    np.testing.assert_allclose(jr, expected, atol=1e-6)
    np.testing.assert_allclose(jr[1], [-1.047, 4.189], atol=1e-3)
    np.testing.assert_allclose(jr[2], [-2.697, -0.916], atol=1e-3)
    assert np.all(mj_model.jnt_limited[1:])
    # joints, actuators, torque limit, order
    assert tuple(mj_model.joint(i).name for i in range(1, 13)) == c.JOINT_NAMES
    np.testing.assert_array_equal(ids.qpos_adr, np.arange(7, 19))
    np.testing.assert_array_equal(ids.qvel_adr, np.arange(6, 18))
    np.testing.assert_allclose(mj_model.actuator_ctrlrange, [[-33.5, 33.5]] * 12)
    np.testing.assert_allclose(mj_model.actuator_gear[:, 0], 1.0)
    np.testing.assert_allclose(mj_model.key("home").qpos[7:], c.Q_DEFAULT)
    assert mj_model.opt.timestep == c.SIM_DT


def test_only_feet_and_knees_collide(mj_model, ids):
    col = lambda g1, g2: bool(
        (mj_model.geom_contype[g1] & mj_model.geom_conaffinity[g2])
        or (mj_model.geom_contype[g2] & mj_model.geom_conaffinity[g1]))
    pairs = {(g1, g2) for g1 in range(mj_model.ngeom) for g2 in range(g1 + 1, mj_model.ngeom) if col(g1, g2)}
    assert pairs == {(ids.floor_geom, int(g)) for g in (*ids.foot_geoms, *ids.knee_geoms)}
    assert [mj_model.geom(int(g)).name for g in ids.knee_geoms] == list(c.KNEE_GEOMS)
    np.testing.assert_allclose(mj_model.geom_size[ids.knee_geoms, 0], c.KNEE_RADIUS)
    np.testing.assert_array_equal(mj_model.geom_bodyid[ids.knee_geoms], ids.calf_bodies)  # at the knee joints
    np.testing.assert_allclose(mj_model.geom_pos[ids.knee_geoms], 0.0)


# --- MJX ----------------------------------------------------------------------------------------


def test_mjx_step_runs(mj_model, mjx_model, step):
    d = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, d, mj_model.key("home").id)
    d = mjx.put_data(mj_model, d)
    for _ in range(3):
        d = step(mjx_model, d)
    assert not np.isnan(np.asarray(d.qpos)).any()
    assert not np.isnan(np.asarray(d.sensordata)).any()


def test_standing_pd(standing):
    d, z, gz = standing
    assert 0.25 < z.min() and z.max() < 0.35, (z.min(), z.max())
    assert gz.max() < -0.95
    assert z[-1] == pytest.approx(0.280, abs=0.01)  # measured 0.2801 (Kp = 30 sags ~2.2 cm; Kp 20: 0.2665)


def test_base_state_and_contacts_standing(mj_model, mjx_model, step, standing):
    d = mjx.put_data(mj_model, standing[0])
    out = step(mjx_model, d)  # sensors/contacts describe the state before the step, i.e. `d`
    bs = am.base_state(mjx_model, out)
    r = np.asarray(out.xmat[1])
    np.testing.assert_allclose(bs.gyro, d.qvel[3:6], atol=1e-5)
    np.testing.assert_allclose(bs.local_linvel, r.T @ np.asarray(d.qvel[:3]), atol=1e-5)
    np.testing.assert_allclose(bs.quat, d.qpos[3:7], atol=1e-5)
    np.testing.assert_allclose(bs.projected_gravity, -r[2], atol=1e-5)
    np.testing.assert_array_equal(am.foot_contact(mjx_model, out), np.ones(4))
    np.testing.assert_allclose(am.foot_positions(out)[:, 2], c.FOOT_RADIUS, atol=2e-3)
    forces = np.asarray(jax.jit(am.foot_contact_forces)(mjx_model, out))
    # the floor carries the robot: normal forces sum to m g (standing still), all pushing up
    assert np.all(forces[:, 2] > 10)
    assert forces[:, 2].sum() == pytest.approx(c.MASS_TOTAL * 9.81, rel=0.02)


def test_no_contact_in_the_air(mj_model, mjx_model, step):
    d = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, d, mj_model.key("home").id)
    d.qpos[2] += 0.2
    out = step(mjx_model, mjx.put_data(mj_model, d))
    np.testing.assert_array_equal(am.foot_contact(mjx_model, out), np.zeros(4))
    np.testing.assert_allclose(jax.jit(am.foot_contact_forces)(mjx_model, out), 0.0, atol=1e-6)
    assert out.qacc[2] == pytest.approx(-9.81, abs=1e-3)  # free fall


# --- payload / CoM shift ------------------------------------------------------------------------


def test_add_payload_mass_and_com(mjx_model):
    m = jax.jit(am.add_payload)(mjx_model, 2.0, jnp.array([0.1, 0.0, 0.05]))
    assert float(m.body_mass.sum()) == pytest.approx(12.453 + 2.0, abs=1e-5)
    assert float(m.body_mass[1]) == pytest.approx(6.713, abs=1e-6)
    # c1 = (4.713 * (0.012731, 0.002186, 0.000515) + 2 * (0.1, 0, 0.05)) / 6.713
    #    = ((0.060001 + 0.2), 0.010303, (0.002427 + 0.1)) / 6.713 = (0.038731, 0.001535, 0.015258)
    np.testing.assert_allclose(m.body_ipos[1], [0.038731, 0.001535, 0.015258], atol=2e-6)
    assert float(m.body_subtreemass[0]) == pytest.approx(14.453, abs=1e-5)
    # negative payload (Table II -1 kg) at the origin: c1 = 4.713 c0 / 3.713
    m = am.add_payload(mjx_model, -1.0, jnp.zeros(3))
    assert float(m.body_mass[1]) == pytest.approx(3.713, abs=1e-6)
    np.testing.assert_allclose(m.body_ipos[1], [0.016160, 0.002775, 0.000654], atol=2e-6)


def test_add_payload_parallel_axis(mjx_model):
    i0 = np.asarray(am.body_inertia_matrix(mjx_model, 1))
    c0 = np.asarray(mjx_model.body_ipos[1])
    # a point mass at the CoM adds no inertia
    m = am.add_payload(mjx_model, 3.0, jnp.asarray(c0))
    np.testing.assert_allclose(m.body_ipos[1], c0, atol=1e-7)
    np.testing.assert_allclose(am.body_inertia_matrix(m, 1), i0, atol=1e-7)
    # 1 kg 0.1 m above the CoM: two-body reduced mass mu = 4.713 * 1 / 5.713 = 0.824960;
    # Ixx, Iyy grow by mu * 0.1^2 = 0.0082496, Izz and the products of inertia are unchanged
    m = am.add_payload(mjx_model, 1.0, jnp.asarray(c0 + [0, 0, 0.1]))
    np.testing.assert_allclose(am.body_inertia_matrix(m, 1) - i0, np.diag([0.0082496, 0.0082496, 0]), atol=1e-7)
    # a general offset, against the tensor summed directly about the new CoM
    off = np.array([0.05, -0.03, 0.08])
    m = am.add_payload(mjx_model, 10.0, jnp.asarray(off))
    c1 = np.asarray(m.body_ipos[1])
    steiner = lambda mass, r: mass * (r @ r * np.eye(3) - np.outer(r, r))
    expected = i0 + steiner(4.713, c0 - c1) + steiner(10.0, off - c1)
    np.testing.assert_allclose(am.body_inertia_matrix(m, 1), expected, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(m.body_iquat[1]), 1.0, atol=1e-6)


def test_shift_com(mjx_model):
    m = jax.jit(am.shift_com)(mjx_model, jnp.array([0.05, -0.05, 0.0]))
    np.testing.assert_allclose(m.body_ipos[1], [0.062731, -0.047814, 0.000515], atol=1e-7)
    assert float(m.body_mass[1]) == pytest.approx(4.713)
    np.testing.assert_allclose(m.body_inertia, mjx_model.body_inertia)


def test_payload_batch_vmaps_step(mj_model, mjx_model):
    mass = jnp.array([0.0, 10.0])
    offset = jnp.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.02]])
    model, axes = am.payload_batch(mjx_model, mass, offset)
    assert model.body_mass.shape == (2, mj_model.nbody)
    assert model.body_inertia.shape == (2, mj_model.nbody, 3)
    assert model.geom_size.shape == (mj_model.ngeom, 3)  # unbatched
    np.testing.assert_allclose(model.body_mass.sum(-1), [12.453, 22.453], atol=1e-4)
    d = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, d, mj_model.key("home").id)
    d.qpos[2] += 0.2
    data = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), mjx.put_data(mj_model, d))
    out = jax.jit(jax.vmap(mjx.step, in_axes=(axes, 0)))(model, data)
    np.testing.assert_allclose(out.qacc[:, 2], -9.81, atol=1e-3)  # both fall freely
    contact = jax.vmap(am.foot_contact, in_axes=(None, 0))(mjx_model, out)
    np.testing.assert_array_equal(contact, np.zeros((2, 4)))


def test_stale_invweight0_does_not_matter(mj_model, mjx_model, step, standing):
    """MuJoCo issue 1607: add_payload leaves body/dof_invweight0 at the unloaded values.

    Reference: MuJoCo C with the same body_mass/ipos/inertia/iquat and mj_setConst. Measured:
    max |qacc_mjx - qacc_C| = 0.005 for 10 kg (|qacc| up to 28), of which stale invweight0
    accounts for 0.004 (C with and without mj_setConst) and float32 MJX vs float64 C the rest;
    without payload MJX and C differ by 0.003.
    """
    d_c = standing[0]
    mp = am.add_payload(mjx_model, 10.0, jnp.zeros(3))
    qacc_mjx = np.asarray(step(mp, mjx.put_data(mj_model, d_c)).qacc)

    m_c = am.load_mj_model()
    for f in am.PAYLOAD_FIELDS:
        getattr(m_c, f)[:] = np.asarray(getattr(mp, f))
    mujoco.mj_setConst(m_c, mujoco.MjData(m_c))
    assert not np.allclose(m_c.body_invweight0, mj_model.body_invweight0, rtol=0.1)  # they did change
    d = mujoco.MjData(m_c)
    d.qpos[:], d.qvel[:], d.ctrl[:] = d_c.qpos, d_c.qvel, d_c.ctrl
    d.qacc_warmstart[:] = d_c.qacc_warmstart
    mujoco.mj_forward(m_c, d)

    assert np.abs(d.qacc).max() > 5  # the payload really loads the robot (trunk z acc about -4.2)
    np.testing.assert_allclose(qacc_mjx, d.qacc, atol=0.02)
    assert qacc_mjx[2] == pytest.approx(d.qacc[2], abs=1e-3)
