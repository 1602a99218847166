"""Tests of the mechanism study (Section IV analysis; eval/mechanism.py, mechanism_stats.py,
mechanism_report.py): the stance/swing split and stance phase on crafted contacts, the statistics
and the Eq. (7) fit on synthetic data, a standing robot through the study's own rollout, and the
experiment end to end (2 robots x 0.2 s, untrained policy). J^T F itself is tested against
MuJoCo C in tests/test_contact.py."""

import json

import jax
import numpy as np
import pytest

from envs.a1 import constants as c
from envs.a1 import disturbance as D
from eval import __main__ as cli
from eval import experiments
from eval import mechanism as mech
from eval import mechanism_stats as stats
from eval import policies

# ---- stance / swing split on crafted contacts ----------------------------------------------------


def test_stance_mask_and_phase_from_crafted_contacts():
    seq = np.array([0, 1, 1, 1, 0, 0, 1, 1, 0], float)
    contact = np.zeros((9, 1, 4))
    contact[:, 0, 1] = seq  # FL walks; FR, RR, RL in the air
    contact[:, 0, 2] = [1, 1, 0, 0, 0, 0, 0, 1, 1]  # RR: runs cut by both window ends
    stance = stats.stance_mask(contact)
    assert stance.shape == (9, 1, 12)
    np.testing.assert_array_equal(stance[:, 0, 3:6], np.repeat(seq[:, None] > 0.5, 3, 1))  # FL's 3 joints
    assert not stance[:, 0, :3].any() and not stance[:, 0, 9:].any()
    phase = stats.stance_phase(contact)[:, 0]
    np.testing.assert_allclose(phase[:, 1], [np.nan, 0, 1 / 3, 2 / 3, np.nan, np.nan, 0, 0.5, np.nan])
    assert np.isnan(phase[:, 2]).all() and np.isnan(phase[:, 0]).all()  # cut runs and swing: unknown
    td = stats.touchdown_mask(contact)[:, 0]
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
    on = stats.stance_mask(contact)
    q = rng.normal(size=(T, R, 12)) * 0.1
    gap = rng.uniform(0.05, 0.15, size=(T, R, 12))
    a = q + np.where(on, gap, 0.0)  # tracks in swing, a gap in stance
    tau_m = np.where(on, 2.0 * c.KP * gap + 1.0, 0.0)  # tau_m = 2 tau_e + 1 in stance, 0 in swing
    alive = np.ones((T, R))
    alive[30:, 1] = 0.0  # robot 1 falls: its later samples do not count
    rec = _record(T, R, a=a, q=q, tau_m=tau_m, contact=contact, alive=alive)
    rows = {(r["phase"], r["joint"]): r for r in stats.joint_stats(rec, np.arange(R), 4, "crafted")}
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
    rows = [r for r in stats.joint_stats(rec, np.arange(4), int(round(1.0 / dt)), "stand") if r["phase"] == "stance"]
    for r in rows:
        assert r["n"] == 200
        assert r["corr"] > 0.95 and 0.9 < r["slope"] < 1.15 and r["r2_identity_with_bias"] > 0.9, r


def test_agreement_identity():
    x = np.linspace(-1, 1, 50)
    ag = stats.agreement(x, x)
    assert ag["corr"] == pytest.approx(1.0) and ag["slope"] == pytest.approx(1.0) and ag["r2_identity"] == pytest.approx(1.0)
    assert stats.agreement(x, -x)["corr"] == pytest.approx(-1.0)


# ---- Eq. (7) fit -----------------------------------------------------------------------------------


def test_fit_recovers_known_gain():
    rng = np.random.default_rng(1)
    k_true = np.array([35.0, -8.0, 12.0])
    phi = rng.normal(0.05, 0.1, size=(2000, 3))
    dtau = phi * k_true + rng.normal(0, 0.1, size=phi.shape)
    for j in range(3):
        fit = stats.fit_gain(phi[:, j], dtau[:, j])
        assert fit["k_u"] == pytest.approx(k_true[j], rel=0.02)
        assert fit["r2"] > 0.95 and fit["corr"] * np.sign(k_true[j]) > 0.95 and fit["n"] == 2000
    const = stats.fit_gain(np.full(10, 0.2), np.full(10, 3.0))  # a constant torque, constant phi
    assert const["k_u"] == pytest.approx(15.0) and const["r2"] == pytest.approx(1.0) and const["corr"] is None
    none = stats.fit_gain(phi[:, 0], np.zeros(2000))
    assert none["k_u"] == pytest.approx(0.0) and none["r2"] is None


def test_demanded_torque_joint_torque_and_payload():
    T, R = 12, 1
    contact = np.zeros((T, R, 4))
    contact[1:5] = 1.0  # one full stance interval of 4 samples: phases 0, .25, .5, .75
    tau_m = np.zeros((T, R, 12))
    tau_m[1:5, 0, :] = np.arange(4)[:, None] * 1.0 + 10.0
    nominal = _record(T, R, tau_m=tau_m, contact=contact)
    profile = stats.nominal_profile(nominal, np.arange(R), 0)
    np.testing.assert_allclose(profile[1], 11.5)  # overall stance mean
    leg = stats.demanded_torque(nominal, np.arange(R), D.leg_torque("FR"), profile)
    np.testing.assert_allclose(leg[3, 0, :3], [10.3, -4.82, -5.88], rtol=1e-6)  # -tau_d
    np.testing.assert_allclose(leg[3, 0, 3:], 0.0)
    loaded = _record(T, R, tau_m=tau_m + 5.0 * (contact.repeat(3, -1) > 0), contact=contact)
    dtau = stats.demanded_torque(loaded, np.arange(R), D.payload(10.0), profile)
    np.testing.assert_allclose(dtau[1:5, 0], 5.0, atol=1e-9)  # phase-matched: exactly the extra 5 Nm


def test_the_studys_statistics_come_from_its_records_alone():
    """mechanism.analyse on crafted records of every group (no simulation): all feet step with a
    period of 8 samples (stance 4); nominal tau_m = 10 + (sample in the stance run); every payload
    robot has 7 Nm more in stance; a - q_r = 0.1 rad; K_hat = 3 for RL2AC. By hand: the payloads'
    Delta_tau is 7 Nm on every joint, so K_u = 7 / 0.1 = 70 with R^2 = 1; the RF torque's is
    -tau_d on the FR leg (K_u = 10.3 / 0.1 = 103 at its hip) and 0 elsewhere; 16 of the 36
    samples after t0 = 4 are stance (duty 4/9)."""
    gs = mech.groups()
    gidx = np.array([r.group for r in mech.rows(gs, 2)])
    T, B, t0 = 40, gidx.size, 4
    pos = np.arange(T) % 8
    on = (pos < 4).astype(float)[:, None, None] * np.ones((1, B, 4))
    stance = np.repeat(on, 3, axis=-1) > 0  # [T, B, 12]
    disturbed = np.array([gs[g].mode != "original" for g in gidx])
    tau_m = np.where(stance, 10.0 + pos[:, None, None] + 7.0 * disturbed[None, :, None], 0.0)
    q_ref = np.full((T, B, 12), 0.2)
    proposed = np.array([gs[g].mode == "proposed" for g in gidx])
    k_hat = np.broadcast_to(3.0 * proposed[None, :, None], (T, B, 12))
    rec = _record(T, B, a=q_ref + 0.1, q_ref=q_ref, tau_m=tau_m, contact=on, k_hat=k_hat, vx=np.full((T, B), 0.25))
    res = mech.analyse(rec, gidx, gs, t0, 0.02)
    assert [r["condition"] for r in res["rows"]] == [g.name for g in gs]
    for r in res["rows"]:
        assert r["mean_vx"] == pytest.approx(0.25) and r["fall_rate"] == 0.0
        np.testing.assert_allclose(r["duty_factor"], 16 / 36)
    assert all(r["n"] == 5 * 2 * 16 for r in res["pooled"] if r["phase"] == "stance")  # Part A robots only
    eq7 = {(r["disturbance"], r["joint"]): r for r in res["eq7"]}
    assert len(eq7) == 12 * len(mech.disturbances())
    for name in ("payload_19kg", "payload_10kg", "dumbbell_3kg_right"):
        for j in stats.JOINTS:
            r = eq7[name, j]
            for mode in ("baseline", "proposed"):
                assert r[f"dtau_mean_{mode}"] == pytest.approx(7.0)
                assert r[f"k_u_{mode}"] == pytest.approx(70.0) and r[f"r2_{mode}"] == pytest.approx(1.0)
            assert r["k_hat_final"] == pytest.approx(3.0)
    for j, tau_d in zip(("FR_hip", "FR_thigh", "FR_calf"), D.RF_LEG_TORQUE):
        assert eq7["rf_torque", j]["dtau_mean_baseline"] == pytest.approx(-tau_d, rel=1e-6)
        assert eq7["rf_torque", j]["k_u_baseline"] == pytest.approx(-tau_d / 0.1, rel=1e-6)
    assert eq7["rf_torque", "RL_calf"]["k_u_baseline"] == 0.0 and eq7["rf_torque", "RL_calf"]["r2_baseline"] is None
    for j, tau_d in zip(("FR_hip", "FR_thigh", "FR_calf"), experiments.RF_TORQUE_HIP_MIRRORED):  # the hip's sign flipped
        assert eq7["rf_torque_hip_mirrored", j]["k_u_baseline"] == pytest.approx(-tau_d / 0.1, rel=1e-6)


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
    assert res["settings"]["device"]["platform"] == "cpu"
    assert "on CPU, " in (d / "table.md").read_text()
    assert res["joints"] == stats.JOINTS
    n_groups = len(mech.COMMANDS) + 2 * len(mech.disturbances())
    assert len(res["rows"]) == n_groups and all(r["num_robots"] == 2 for r in res["rows"])
    assert {r["mode"] for r in res["rows"]} == {"original", "baseline", "proposed"}
    per_group = 12 * len(stats.PHASES)
    assert len(res["pooled"]) == per_group and len(res["per_joint"]) == per_group * n_groups
    keys = {"phase", "joint", "n", "gap_mean", "tau_e_rms", "tau_m_rms", "corr", "slope", "r2_fit", "r2_identity"}
    for r in res["pooled"] + res["per_joint"]:
        assert keys <= set(r) and r["phase"] in stats.PHASES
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


def test_qref_lead_splits_the_error_into_prediction_and_half_step():
    """studies.qref_lead on made-up records: a joint sweeping at a constant rate with a perfect
    q_r (q_ref[t] = q[t]) shows e_mid = the half step and no prediction error; swing samples and
    the first t0 samples are left out."""
    from studies.qref_lead import lead_stats

    T, B = 20, 2
    t = np.arange(T, dtype=float)[:, None, None]
    q = np.broadcast_to(0.01 * t, (T, B, 12)).copy()  # +0.01 rad per step on every joint
    q_ref = q + 0.002 * np.sin(t)  # a small prediction error ...
    q_ref[:, 1] = q[:, 1]  # ... except robot 1: perfect
    contact = np.ones((T, B, 4))
    contact[:, 0] = 0.0  # robot 0 never in stance: left out
    contact[:5, 1] = 0.0
    rows = lead_stats(q, q_ref, contact, t0=3)
    r = rows[4]
    assert r["samples"] == T - 1 - 5  # steps whose both ends are in stance
    assert r["mean_half_step"] == pytest.approx(0.005) and r["mean_pred_error"] == pytest.approx(0.0, abs=1e-12)
    assert r["mean_e_mid"] == pytest.approx(0.005)
