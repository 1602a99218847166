"""studies/k_hat_drift.py's per-joint readout (Eq. 15: comp = stance * K_hat * phi), on a
hand-made Group: no rollout."""

import numpy as np

from studies import k_hat_drift
from eval import sweeps


def _group(T=100, R=3):
    dist, command = k_hat_drift.DISTURBANCES["rf_torque_hip_mirrored"]
    cond = sweeps.Condition("rf_torque_hip_mirrored|x", dist, command=command, modes=("proposed",))
    t = np.arange(T)
    contact = np.zeros((T, 4), np.float32)
    contact[:, 0] = (t % 4) < 1  # FR in stance a quarter of the time
    contact[:, 1:] = 1.0
    comp = np.zeros((T, 12), np.float32)
    comp[:, :3] = contact[:, :1] * np.array([-2.0, -1.0, 0.5])  # only in stance, as the gate gives
    a = np.full((T, 12), 0.3, np.float32)
    q_ref = np.full((T, 12), 0.1, np.float32)
    k_hat = np.tile(np.linspace(0, 5, T)[:, None], (1, 12)).astype(np.float32)
    mean_trace = {"tau_comp": comp, "k_hat": k_hat}
    sample = {"contact": contact, "tau_comp": comp, "a": a, "q_ref": q_ref}
    per_robot = {"fell": np.array([True, False, False][:R])}
    return sweeps.Group(cond, "proposed", per_robot, mean_trace, sample, np.zeros((T, R, 2)))


def test_per_joint_separates_stance_from_the_swing_average():
    g = _group()
    r = k_hat_drift._per_joint(g, dt=0.02, warmup=0.0)
    np.testing.assert_allclose(r["disturbance_torque"][:3], k_hat_drift.RF_TORQUE_HIP_MIRRORED, rtol=1e-6)
    assert not np.any(r["disturbance_torque"][3:])
    np.testing.assert_allclose(r["stance_fraction"][:3], 0.25)
    np.testing.assert_allclose(r["stance_fraction"][3:], 1.0)
    np.testing.assert_allclose(r["tau_comp_stance_mean"][:3], [-2.0, -1.0, 0.5], rtol=1e-6)
    np.testing.assert_allclose(r["tau_comp_mean"][:3], [-0.5, -0.25, 0.125], rtol=1e-6)  # x 1/4
    np.testing.assert_allclose(r["phi_abs_mean"], 0.2, rtol=1e-5)
    np.testing.assert_allclose(r["k_hat_end"], 5.0, rtol=1e-6)
    assert r["sample_robot_fell"] is True


def test_per_joint_drops_the_warmup():
    g = _group(T=100)
    g.sample["tau_comp"][:48, 0] = 100.0  # a wild start that the warm-up must cut
    g.mean_trace["tau_comp"][:48, 0] = 100.0
    r = k_hat_drift._per_joint(g, dt=0.02, warmup=0.96)  # 48 steps: 52 left, 13 in stance
    assert abs(r["tau_comp_mean"][0] + 0.5) < 1e-5
    assert abs(r["tau_comp_stance_mean"][0] + 2.0) < 1e-5
