"""Tests of envs/a1/contact.py (the contact torque J^T F of Section IV) against MuJoCo C: a robot
that has stood under PD for 3 s, its feet's forces, the contact torque, its identity with
qfrc_constraint and the static balance with the PD torque; and no contact torque in the air."""

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs.a1 import constants as c
from envs.a1 import contact
from envs.a1 import model as a1_model

G = 9.81


def _pd(d):
    return c.KP * (c.Q_DEFAULT - d.qpos[7:19]) - c.KD * d.qvel[6:18]


@pytest.fixture(scope="module")
def standing():
    """A robot that has stood under PD at the default pose for 3 s (MuJoCo C), forward'ed."""
    mj = a1_model.load_mj_model()
    d = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, d, mj.key(c.HOME_KEYFRAME).id)
    for _ in range(3000):
        d.ctrl[:] = _pd(d)
        mujoco.mj_step(mj, d)
    d.ctrl[:] = _pd(d)
    mujoco.mj_forward(mj, d)
    return mj, d


@pytest.fixture(scope="module")
def mjx_terms():
    """jit(data -> (F [4, 3], tau_m [12], per-contact force, J, qfrc_constraint, contact geoms,
    model.foot_contact_forces [4, 3])) after mjx.forward."""

    def fn(m, d):
        d = mjx.forward(m, d)
        feet, tau_m = contact.contact_torque(m, d)
        force, jac, _ = contact.contact_terms(m, d)
        return feet, tau_m, force, jac, d.qfrc_constraint, d._impl.contact.geom, a1_model.foot_contact_forces(m, d)

    return jax.jit(fn)


def _c_contacts(mj, d):
    """MuJoCo C: ground force on each foot [4, 3] (world) and -sum J^T f over the joints [12]."""
    ids = a1_model.default_ids()
    feet, tau = np.zeros((4, 3)), np.zeros(12)
    f6, jacp = np.zeros(6), np.zeros((3, mj.nv))
    for i in range(d.ncon):
        con = d.contact[i]
        mujoco.mj_contactForce(mj, d, i, f6)  # contact frame, force on geom2
        foot_geom, sign = (con.geom2, 1.0) if con.geom2 in ids.foot_geoms else (con.geom1, -1.0)
        f = sign * con.frame.reshape(3, 3).T @ f6[:3]
        feet[list(ids.foot_geoms).index(foot_geom)] += f
        mujoco.mj_jac(mj, d, jacp, None, con.pos, mj.geom_bodyid[foot_geom])
        tau -= jacp[:, 6:18].T @ f
    return feet, tau


def test_standing_contact_forces_balance_weight_and_match_mujoco_c(standing, mjx_terms):
    mj, d = standing
    assert np.abs(d.qvel).max() < 0.2, "not standing still"
    m = a1_model.load_mjx_model(mj)
    feet, tau_m, force, jac, qfrc_constraint, geom, model_feet = (np.asarray(x) for x in mjx_terms(m, mjx.put_data(mj, d)))
    np.testing.assert_allclose(feet, model_feet, atol=1e-4)  # the same decoding as the env's foot forces
    weight = mj.body_subtreemass[0] * G  # 12.453 kg
    assert feet[:, 2].sum() == pytest.approx(weight, rel=0.02)  # measured 0.4 %
    assert np.all(feet[:, 2] > 0.15 * weight)  # every foot carries load
    c_feet, c_tau = _c_contacts(mj, d)
    np.testing.assert_allclose(feet, c_feet, atol=0.5)  # N; measured <= 0.09 N
    np.testing.assert_allclose(tau_m, c_tau, atol=0.05)  # Nm; measured <= 0.012 Nm
    np.testing.assert_allclose(c_tau, -d.qfrc_constraint[6:18], atol=1e-9)  # C: only the feet constrain
    np.testing.assert_allclose(tau_m, -qfrc_constraint[6:18], atol=1e-3)  # the same identity in MJX
    # Sign: in static stance the PD torque balances tau_m plus the leg's own gravity (qfrc_bias).
    np.testing.assert_allclose(d.ctrl, tau_m + d.qfrc_bias[6:18], atol=0.1)  # measured <= 0.015 Nm
    assert np.all(tau_m[2::3] > 3.0)  # calves: the knee must extend against the ground reaction
    # A foot's force loads only its own leg's joints; the knee spheres' contacts (in the contact
    # list, not touching while standing) carry no force into J^T F.
    ids = a1_model.default_ids()
    assert jac.shape[0] == 8  # 4 foot and 4 knee sphere-plane contacts
    for i in range(jac.shape[0]):
        feet_here = [k for k in range(4) if ids.foot_geoms[k] in geom[i]]
        if not feet_here:
            assert set(geom[i].tolist()) & set(ids.knee_geoms.tolist()), geom[i]
            np.testing.assert_array_equal(force[i], 0.0)
            continue
        foot = feet_here[0]
        other = np.ones(12, bool)
        other[3 * foot:3 * foot + 3] = False
        assert np.abs(jac[i][:, other]).max() == 0.0 and np.abs(jac[i][:, ~other]).max() > 0.01


def test_no_contact_torque_in_the_air(standing, mjx_terms):
    mj, d0 = standing
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = d0.qpos, 0.0
    d.qpos[2] += 0.5
    feet, tau_m = (np.asarray(x) for x in mjx_terms(a1_model.load_mjx_model(mj), mjx.put_data(mj, d))[:2])
    np.testing.assert_allclose(feet, 0.0, atol=1e-6)
    np.testing.assert_allclose(tau_m, 0.0, atol=1e-6)
