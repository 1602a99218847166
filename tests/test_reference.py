"""The CENet's reference for now (rl2ac_jax/reference.py) and the laws that use it: the ramp
between the last two 50 Hz predictions by hand, and a joint that moves as the policy expected
leaves the "now" laws nothing to integrate or estimate, while the 20 ms-ahead q_ref does not.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rl2ac_jax import dob, integral, reference

DT, T = 0.001, 0.004  # 4 substeps per policy step


def test_the_ramp_by_hand_across_two_policy_steps_and_a_held_prediction():
    q0 = jnp.array([0.1, -0.2])
    p1, p2 = jnp.array([0.5, 0.2]), jnp.array([0.3, 0.6])
    s, got, slope = reference.init(2), [], []
    for q_ref in [p1] * 4 + [p2] * 4 + [p2] * 2:  # two steps, then the same q_r again
        s, r, r_dot = reference.now(s, q_ref, q0, DT, T)
        got.append(np.asarray(r))
        slope.append(np.asarray(r_dot))
    frac = np.array([0.0, 0.25, 0.5, 0.75])[:, None]
    want = np.concatenate([q0 + frac * (p1 - q0),  # first step: from the measured q
                           p1 + frac * (p2 - p1),  # second: from the last prediction
                           np.repeat(p2[None], 2, 0)])  # held q_r: the ramp reaches its end and stays
    np.testing.assert_allclose(np.stack(got), want, rtol=1e-6, atol=1e-7)
    want_dot = np.stack([(p1 - q0) / T] * 4 + [(p2 - p1) / T] * 6)  # the expected velocity, rad/s
    np.testing.assert_allclose(np.stack(slope), want_dot, rtol=1e-5, atol=1e-5)


def _expected_motion(law, params, steps=5, n=3):
    """A joint that moves exactly as the policy expects: q_r[k] = q(t_{k+1}) on a sweep of
    constant speed, q handed to the law at each substep's start (as the env does). Returns the
    law's state at the end."""
    v = jnp.array([2.0, -1.0, 0.5])  # rad/s, the stance sweep
    s = law.init(params, n)
    for k in range(steps):
        q_ref = (k + 1) * T * v
        for j in range(4):
            t = k * T + j * DT
            s, _ = law.step(params, s, jnp.zeros(n), q_ref, t * v, v, jnp.zeros(n), jnp.ones(n))
    return s


def test_integral_now_integrates_nothing_on_the_expected_motion_q_ref_does():
    base = integral.Params(kp=30.0, kd=0.75, ki=100.0, tau_i_max=50.0, policy_dt=T)
    now = _expected_motion(integral, base.replace(error="q_ref_now"))
    lead = _expected_motion(integral, base)
    assert np.abs(np.asarray(now.xi)).max() < 1e-8  # float32 rounding only
    # q_ref is 4, 3, 2, 1 substeps ahead of q: xi = dt * sum of the leads, of the sweep's sign
    want = DT * np.array([2.0, -1.0, 0.5]) * DT * 5 * (4 + 3 + 2 + 1)
    np.testing.assert_allclose(np.asarray(lead.xi), want, rtol=1e-4)


def test_dob_now_takes_the_policys_pd_along_the_reference_for_now():
    base = dob.Params(kp=30.0, kd=0.75, inertia=0.05, cutoff=40.0, d_max=15.0, policy_dt=T)
    a, q_ref, q = jnp.array([0.3, 0.1]), jnp.array([0.2, 0.4]), jnp.array([0.0, 0.2])
    qd, tau_m = jnp.array([1.0, -1.0]), jnp.array([2.0, 3.0])
    s1, _ = dob.step(base.replace(reference="now"), dob.init(base, 2), a, q_ref, q, qd, tau_m, jnp.ones(2))
    r, r_dot = q, (q_ref - q) / T  # the first substep of the first step: the ramp starts at the measured q
    tau_o = tau_m - (30.0 * (a - r) - 0.75 * r_dot)
    np.testing.assert_allclose(np.asarray(s1.p), 0.001 * 40.0 * (40.0 * 0.05 * qd + tau_o), rtol=1e-5, atol=1e-6)
    q2 = q + 0.01
    s2, _ = dob.step(base.replace(reference="now"), s1, a, q_ref, q2, qd, tau_m, jnp.ones(2))
    r2 = q + 0.25 * (q_ref - q)  # the second substep: a quarter of the way from the start to q_ref
    p2 = np.asarray(s1.p) + 0.001 * 40.0 * (40.0 * 0.05 * qd + tau_m - (30.0 * (a - r2) - 0.75 * r_dot) - np.asarray(s1.p))
    np.testing.assert_allclose(np.asarray(s2.p), p2, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match=r"^Params.reference='later': must be one of"):
        dob.Params(reference="later")
    with pytest.raises(ValueError, match=r"^Params.policy_dt=0.0: must be > 0$"):
        integral.Params(policy_dt=0.0)


def test_jit_equals_eager_for_the_now_laws():
    for law, p in ((integral, integral.Params(error="q_ref_now", policy_dt=T)), (dob, dob.Params(reference="now", policy_dt=T))):
        eager = _expected_motion(law, p, steps=2)
        jitted = jax.jit(lambda p: _expected_motion(law, p, steps=2))(p)
        for x, y in zip(jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
