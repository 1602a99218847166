"""Tests of eval/mechanism.py (Section IV analysis): J^T F against MuJoCo C for a standing robot,
the stance/swing split and stance phase on crafted contacts, the Eq. (7) fit on synthetic data,
and the experiment end to end (2 robots x 0.2 s, untrained policy)."""

import json

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs.a1 import constants as c
from envs.a1 import disturbance as D
from envs.a1 import model as a1_model
from eval import __main__ as cli
from eval import experiments
from eval import mechanism as mech
from eval import policies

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
    """jit(data -> (F [4, 3], tau_m [12], per-contact force, J, qfrc_constraint)) after mjx.forward."""

    def fn(m, d):
        d = mjx.forward(m, d)
        feet, tau_m = mech.contact_torque(m, d)
        force, jac, _ = mech.contact_terms(m, d)
        return feet, tau_m, force, jac, d.qfrc_constraint, d._impl.contact.geom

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
    feet, tau_m, force, jac, qfrc_constraint, geom = (np.asarray(x) for x in mjx_terms(m, mjx.put_data(mj, d)))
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


# ---- stance / swing split on crafted contacts ----------------------------------------------------


def test_stance_mask_and_phase_from_crafted_contacts():
    seq = np.array([0, 1, 1, 1, 0, 0, 1, 1, 0], float)
    contact = np.zeros((9, 1, 4))
    contact[:, 0, 1] = seq  # FL walks; FR, RR, RL in the air
    contact[:, 0, 2] = [1, 1, 0, 0, 0, 0, 0, 1, 1]  # RR: runs cut by both window ends
    stance = mech.stance_mask(contact)
    assert stance.shape == (9, 1, 12)
    np.testing.assert_array_equal(stance[:, 0, 3:6], np.repeat(seq[:, None] > 0.5, 3, 1))  # FL's 3 joints
    assert not stance[:, 0, :3].any() and not stance[:, 0, 9:].any()
    phase = mech.stance_phase(contact)[:, 0]
    np.testing.assert_allclose(phase[:, 1], [np.nan, 0, 1 / 3, 2 / 3, np.nan, np.nan, 0, 0.5, np.nan])
    assert np.isnan(phase[:, 2]).all() and np.isnan(phase[:, 0]).all()  # cut runs and swing: unknown
    td = mech.touchdown_mask(contact)[:, 0]
    np.testing.assert_array_equal(np.flatnonzero(td[:, 1]), [1, 6])
    np.testing.assert_array_equal(np.flatnonzero(td[:, 2]), [7])  # t = 0 is not a touch-down


def _record(T, R, **fields):
    z = np.zeros((T, R, 12))
    base = dict(a=z, q=z, qd=z, q_ref=z, kp=np.full((T, R), c.KP), tau_m=z, bias=z, force=np.zeros((T, R, 4, 3)),
                contact=np.zeros((T, R, 4)), k_hat=z, tau_comp=z, vx=np.zeros((T, R)), w_z=np.zeros((T, R)),
                alive=np.ones((T, R)))
    base.update(fields)
    return mech.MechRecord(**base)


def test_joint_stats_split_stance_and_swing():
    T, R = 40, 2
    rng = np.random.default_rng(0)
    contact = np.zeros((T, R, 4))
    contact[::2] = 1.0  # every other sample in stance, all feet
    on = mech.stance_mask(contact)
    q = rng.normal(size=(T, R, 12)) * 0.1
    gap = rng.uniform(0.05, 0.15, size=(T, R, 12))
    a = q + np.where(on, gap, 0.0)  # tracks in swing, a gap in stance
    tau_m = np.where(on, 2.0 * c.KP * gap + 1.0, 0.0)  # tau_m = 2 tau_e + 1 in stance, 0 in swing
    alive = np.ones((T, R))
    alive[30:, 1] = 0.0  # robot 1 falls: its later samples do not count
    rec = _record(T, R, a=a, q=q, tau_m=tau_m, contact=contact, alive=alive)
    rows = {(r["phase"], r["joint"]): r for r in mech.joint_stats(rec, np.arange(R), 4, "crafted")}
    assert len(rows) == 36
    st, sw = rows[("stance", "RL_calf")], rows[("swing", "RL_calf")]
    assert rows[("stance_after_touchdown", "RL_calf")]["n"] == 0  # every stance sample is a touch-down here
    valid = np.ones((T, R), bool)
    valid[:4] = False
    valid[30:, 1] = False
    m = on[..., 11] & valid
    assert st["n"] == m.sum() == 13 + 18 and sw["n"] == (~on[..., 11] & valid).sum()
    assert st["gap_mean"] == pytest.approx(gap[..., 11][m].mean())
    assert sw["gap_mean"] == pytest.approx(0.0) and sw["tau_e_rms"] == pytest.approx(0.0, abs=1e-12)
    assert st["corr"] == pytest.approx(1.0) and st["slope"] == pytest.approx(2.0) and st["intercept"] == pytest.approx(1.0)
    assert st["r2_fit"] == pytest.approx(1.0) and st["r2_identity"] < 0.0  # tau_m = 2 tau_e + 1 is not tau_e
    assert sw["corr"] is None and sw["r2_identity"] is None  # tau_m = 0 in swing


def test_standing_policy_shows_tau_e_equals_tau_m_plus_leg_gravity():
    """The experiment's own rollout on a policy whose answer is known: zero actions (a = q_default)
    make the robots stand under PD, where Kp (a - q) = tau_m + qfrc_bias + Kd q' exactly in statics.
    4 robots, 2 s, the first second left out. Measured: corr >= 0.99, slope 0.98-1.07, R^2 of
    tau_e = tau_m + bias >= 0.98 on every joint."""
    policy, _ = policies.resolve("untrained")
    policy = policy.replace(actor_params=jax.tree_util.tree_map(np.zeros_like, policy.actor_params))
    rec, gidx, dt = mech.simulate(policy, mech.groups()[:1], 4, 2.0)
    assert rec.alive[-1].min() == 1.0 and rec.contact[50:].min() == 1.0  # all four feet down
    rows = [r for r in mech.joint_stats(rec, np.arange(4), int(round(1.0 / dt)), "stand") if r["phase"] == "stance"]
    for r in rows:
        assert r["n"] == 200
        assert r["corr"] > 0.95 and 0.9 < r["slope"] < 1.15 and r["r2_identity_with_bias"] > 0.9, r


def test_agreement_identity():
    x = np.linspace(-1, 1, 50)
    ag = mech.agreement(x, x)
    assert ag["corr"] == pytest.approx(1.0) and ag["slope"] == pytest.approx(1.0) and ag["r2_identity"] == pytest.approx(1.0)
    assert mech.agreement(x, -x)["corr"] == pytest.approx(-1.0)


# ---- Eq. (7) fit -----------------------------------------------------------------------------------


def test_fit_recovers_known_gain():
    rng = np.random.default_rng(1)
    k_true = np.array([35.0, -8.0, 12.0])
    phi = rng.normal(0.05, 0.1, size=(2000, 3))
    dtau = phi * k_true + rng.normal(0, 0.1, size=phi.shape)
    for j in range(3):
        fit = mech.fit_gain(phi[:, j], dtau[:, j])
        assert fit["k_u"] == pytest.approx(k_true[j], rel=0.02)
        assert fit["r2"] > 0.95 and fit["corr"] * np.sign(k_true[j]) > 0.95 and fit["n"] == 2000
    const = mech.fit_gain(np.full(10, 0.2), np.full(10, 3.0))  # a constant torque, constant phi
    assert const["k_u"] == pytest.approx(15.0) and const["r2"] == pytest.approx(1.0) and const["corr"] is None
    none = mech.fit_gain(phi[:, 0], np.zeros(2000))
    assert none["k_u"] == pytest.approx(0.0) and none["r2"] is None


def test_demanded_torque_joint_torque_and_payload():
    T, R = 12, 1
    contact = np.zeros((T, R, 4))
    contact[1:5] = 1.0  # one full stance interval of 4 samples: phases 0, .25, .5, .75
    tau_m = np.zeros((T, R, 12))
    tau_m[1:5, 0, :] = np.arange(4)[:, None] * 1.0 + 10.0
    nominal = _record(T, R, tau_m=tau_m, contact=contact)
    profile = mech.nominal_profile(nominal, np.arange(R), 0)
    np.testing.assert_allclose(profile[1], 11.5)  # overall stance mean
    leg = mech.demanded_torque(nominal, np.arange(R), D.leg_torque("FR"), profile)
    np.testing.assert_allclose(leg[3, 0, :3], [10.3, -4.82, -5.88], rtol=1e-6)  # -tau_d
    np.testing.assert_allclose(leg[3, 0, 3:], 0.0)
    loaded = _record(T, R, tau_m=tau_m + 5.0 * (contact.repeat(3, -1) > 0), contact=contact)
    dtau = mech.demanded_torque(loaded, np.arange(R), D.payload(10.0), profile)
    np.testing.assert_allclose(dtau[1:5, 0], 5.0, atol=1e-9)  # phase-matched: exactly the extra 5 Nm


# ---- the experiment ------------------------------------------------------------------------------


def test_registered_as_custom_runner():
    exp = experiments.REGISTRY["mechanism"]
    assert exp.run is not None and exp.conditions is None


def test_bad_checkpoint_is_one_line_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--experiment", "mechanism", "--checkpoint", "/no/such/ckpt", "--out", str(tmp_path)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err


def test_experiment_end_to_end(tmp_path):
    rc = cli.main(["--experiment", "mechanism", "--checkpoint", "untrained", "--num-robots", "2", "--seconds", "0.2",
                   "--out", str(tmp_path)])
    assert rc == 0
    d = tmp_path / "mechanism"
    res = json.loads((d / "results.json").read_text())
    assert res["experiment"] == "mechanism" and "untrained" in res["settings"]["policy"]
    assert res["joints"] == mech.JOINTS
    n_groups = len(mech.COMMANDS) + 2 * len(mech.disturbances())
    assert len(res["rows"]) == n_groups and all(r["num_robots"] == 2 for r in res["rows"])
    assert {r["mode"] for r in res["rows"]} == {"original", "baseline", "proposed"}
    per_group = 12 * len(mech.PHASES)
    assert len(res["pooled"]) == per_group and len(res["per_joint"]) == per_group * n_groups
    keys = {"phase", "joint", "n", "gap_mean", "tau_e_rms", "tau_m_rms", "corr", "slope", "r2_fit", "r2_identity"}
    for r in res["pooled"] + res["per_joint"]:
        assert keys <= set(r) and r["phase"] in mech.PHASES
        assert r["gap_mean"] is None or r["gap_mean"] >= 0.0
        assert r["corr"] is None or -1.0 - 1e-9 <= r["corr"] <= 1.0 + 1e-9
    assert sum(r["n"] for r in res["pooled"]) > 0
    assert len(res["eq7"]) == 12 * len(mech.disturbances())
    for r in res["eq7"]:
        assert {"k_u_baseline", "r2_baseline", "k_u_proposed", "r2_proposed", "k_hat_final"} <= set(r)
    torque = [r for r in res["eq7"] if r["disturbance"] == "rf_torque"]
    for r, tau_d in zip(torque, D.RF_LEG_TORQUE):  # FR hip, thigh, calf: Delta_tau = -tau_d exactly
        assert r["n_baseline"] == 0 or r["dtau_mean_baseline"] == pytest.approx(-tau_d, rel=1e-5)
    for name in ["fig2_a_vs_q.png", "fig3_scatter.png", "eq7_gains.png", "per_joint.csv", "eq7.csv", "fig2_trace.csv"]:
        assert (d / name).stat().st_size > 0
    assert len(list(d.glob("fig3_tau_*.png"))) == len(mech.COMMANDS)
    table = (d / "table.md").read_text()
    assert "untrained" in table and "say nothing" in table and table.count("|") > 100
