"""The alternative 1 kHz laws: integral action and a disturbance observer, with the
controller's API. One step by hand; on the toy plant (eval/plant.py) each removes a constant
disturbance the policy never saw; jit = eager; vmap over a gain grid = a loop; one-line errors.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from eval import plant
from rl2ac_jax import controller as C
from rl2ac_jax import dob, integral, pytree_params

RNG = np.random.default_rng(0)
N = 12


def _inputs(seed=0):
    r = np.random.default_rng(seed)
    a, q_ref, q, qd, tau_m = (r.normal(size=N).astype(np.float32) for _ in range(5))
    stance = (r.random(N) > 0.4).astype(np.float32)
    return a, q_ref, q, qd, tau_m, stance


def test_integral_step_by_hand():
    p = integral.Params(kp=30.0, kd=0.75, ki=200.0, tau_i_max=5.0)
    a, q_ref, q, qd, tau_m, stance = _inputs()
    s0 = integral.init(p, N).replace(xi=jnp.asarray(RNG.normal(size=N) * 0.01, jnp.float32))
    s1, tau = integral.step(p, s0, a, q_ref, q, qd, tau_m, stance)
    xi = np.clip(np.asarray(s0.xi) + 0.001 * stance * (q_ref - q), -5.0 / 200.0, 5.0 / 200.0)
    want = 30.0 * (a - q) - 0.75 * qd + stance * 200.0 * xi
    np.testing.assert_allclose(np.asarray(s1.xi), xi, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(np.asarray(tau), want, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(s1.tau_comp), stance * 200.0 * xi, rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(np.asarray(s1.tau_comp)) <= 5.0 + 1e-5)  # anti-windup bound
    # error="action" integrates a - q instead
    s1a, _ = integral.step(p.replace(error="action"), s0, a, q_ref, q, qd, tau_m, stance)
    xia = np.clip(np.asarray(s0.xi) + 0.001 * stance * (a - q), -0.025, 0.025)
    np.testing.assert_allclose(np.asarray(s1a.xi), xia, rtol=1e-6, atol=1e-7)


def test_integral_winds_up_only_to_its_bound_and_holds_in_swing():
    p = integral.Params(ki=100.0, tau_i_max=3.0)
    s = integral.init(p, 2)
    e = jnp.array([1.0, 1.0])
    for _ in range(100):  # 0.1 s of a 1 rad error: unclamped xi would be 0.1, Ki xi = 10 Nm
        s, _ = integral.step(p, s, jnp.zeros(2), e, jnp.zeros(2), jnp.zeros(2), jnp.zeros(2), jnp.array([1.0, 0.0]))
    np.testing.assert_allclose(np.asarray(s.tau_comp), [3.0, 0.0], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(s.xi), [0.03, 0.0], rtol=1e-5)


def test_the_swing_leak_decays_the_integral_in_swing_only():
    """swing_leak = mu: in swing xi decays by exp(-dt mu) per substep; in stance the step is the
    held law's (mu = 0)."""
    held = integral.Params(ki=100.0, tau_i_max=3.0)
    leaky = held.replace(swing_leak=20.0)
    xi0 = jnp.array([0.02, 0.02, -0.01], jnp.float32)
    stance = jnp.array([1.0, 0.0, 0.0])
    z, e = jnp.zeros(3), jnp.array([0.5, 0.5, 0.5])
    s_held, s_leak = (integral.init(p, 3).replace(xi=xi0) for p in (held, leaky))
    for _ in range(50):
        s_held, _ = integral.step(held, s_held, z, e, z, z, z, stance)
        s_leak, tau = integral.step(leaky, s_leak, z, e, z, z, z, stance)
    np.testing.assert_allclose(np.asarray(s_leak.xi), [0.03, 0.02 * np.exp(-1.0), -0.01 * np.exp(-1.0)], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(s_held.xi), [0.03, 0.02, -0.01], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(tau), [3.0, 0.0, 0.0], rtol=1e-5)  # swing joints: no compensation
    with pytest.raises(ValueError, match=r"^Params.swing_leak=-1.0: must be >= 0$"):
        integral.Params(swing_leak=-1.0)


def test_dob_step_by_hand():
    p = dob.Params(kp=30.0, kd=0.75, inertia=0.08, cutoff=40.0, d_max=15.0)
    a, q_ref, q, qd, tau_m, stance = _inputs(1)
    s0 = dob.init(p, N).replace(p=jnp.asarray(RNG.normal(size=N), jnp.float32))
    s1, tau = dob.step(p, s0, a, q_ref, q, qd, tau_m, stance)
    tau_o = tau_m - 30.0 * (a - q_ref)
    pp = np.asarray(s0.p) + 0.001 * 40.0 * (40.0 * 0.08 * qd + tau_o - np.asarray(s0.p))
    d_hat = np.clip(40.0 * 0.08 * qd - pp, -15.0, 15.0)
    np.testing.assert_allclose(np.asarray(s1.p), pp, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(s1.d_hat), d_hat, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(tau), 30.0 * (a - q) - 0.75 * qd - stance * d_hat, rtol=1e-5, atol=1e-4)
    s1n, _ = dob.step(p.replace(nominal_load=False), s0, a, q_ref, q, qd, tau_m, stance)
    ppn = np.asarray(s0.p) + 0.001 * 40.0 * (40.0 * 0.08 * qd + tau_m - np.asarray(s0.p))
    np.testing.assert_allclose(np.asarray(s1n.p), ppn, rtol=1e-5, atol=1e-5)
    # inertia_scale multiplies J_n; 0 leaves the acceleration term out (d_hat = -p)
    for js in (0.0, 2.5):
        s1j, _ = dob.step(p.replace(inertia_scale=js), s0, a, q_ref, q, qd, tau_m, stance)
        ppj = np.asarray(s0.p) + 0.001 * 40.0 * (40.0 * js * 0.08 * qd + tau_o - np.asarray(s0.p))
        np.testing.assert_allclose(np.asarray(s1j.d_hat), np.clip(40.0 * js * 0.08 * qd - ppj, -15.0, 15.0),
                                   rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match=r"^Params.inertia_scale=-1.0: must be >= 0$"):
        dob.Params(inertia_scale=-1.0)


def test_dob_in_stance_is_integral_action_plus_damping():
    """With the measured torque the last command (delivered as commanded), the DOB's stance
    compensation is exactly c + h sum_i (PD_{i-1} - E_i) - (1 - h) w J_n qd_k, h = w dt:
    integral action on the PD's torque error, plus a damping (1 - h) w J_n from the nominal inertia
    (dob.py's docstring; RESULTS.md, "What slows the DOB")."""
    w, dt, kp, kd = 30.0, 0.001, 30.0, 0.75
    jn = np.linspace(0.017, 0.035, N).astype(np.float32)
    p = dob.Params(kp=kp, kd=kd, inertia=jn, cutoff=w, d_max=1e3)
    r = np.random.default_rng(3)
    a, q_ref = (r.normal(size=N).astype(np.float32) for _ in range(2))
    qs, qds = (r.normal(size=(40, N)).astype(np.float32) * s for s in (0.2, 2.0))
    state, tau_meas, comps = dob.init(p, N), jnp.zeros(N), []
    for q, qd in zip(qs, qds):
        state, tau = dob.step(p, state, a, q_ref, q, qd, tau_meas, jnp.ones(N))
        tau_meas = tau
        comps.append(np.asarray(state.tau_comp, np.float64))
    h, err = w * dt, kp * (q_ref - qs) - kd * qds  # PD_i - E_i: the PD beyond the policy's load [40, N]
    want = comps[0] + (1 - h) * w * jn * qds[0] + h * np.cumsum(err[:-1], 0) - (1 - h) * w * jn * qds[1:]
    np.testing.assert_allclose(np.stack(comps[1:]), want, rtol=1e-4, atol=2e-4)
    assert np.abs((1 - h) * w * jn * qds[1:]).max() > 0.1  # the damping term is not negligible here


LAWS = {
    "rl2ac": (C, C.Params(kp=20.0, kd=2.0, kappa=1.0, lambda0=3.0, k0=50.0, gamma0=5.0)),
    "integral": (integral, integral.Params(kp=20.0, kd=2.0, ki=20.0, tau_i_max=20.0)),  # stable: ki < kp kd (unit inertia)
    "dob": (dob, dob.Params(kp=20.0, kd=2.0, inertia=1.0, cutoff=30.0, d_max=20.0)),  # the plant's unit inertia
}
D = np.array([[3.0, -2.0, 1.5], [-1.0, 2.5, -3.0]], np.float32)  # Nm, the unseen disturbances


def _steady(law, params, adapt):
    err, _, _ = jax.jit(jax.vmap(lambda d: plant.rollout(params, d, adapt, 5.0, law=law)))(jnp.asarray(D))
    return np.abs(np.asarray(err)[:, -500:]).mean(1)  # [B, 3] mean |q - q_r| over the last 0.5 s


@pytest.fixture(scope="module")
def pd_error():
    return _steady(C, LAWS["rl2ac"][1], adapt=False)  # stance 0: exactly PD


@pytest.mark.parametrize("name", sorted(LAWS))
def test_each_law_removes_a_constant_disturbance_on_the_toy_plant(name, pd_error):
    law, params = LAWS[name]
    np.testing.assert_allclose(pd_error, np.abs(D) / 20.0, rtol=0.02)  # PD settles at d / Kp
    err = _steady(law, params, adapt=True)
    assert np.all(err < pd_error / 5), (name, err, pd_error)


def test_integrating_a_minus_q_fights_the_policy(pd_error):
    """error="action": the integral drives q to a, i.e. PHI0 away from where the policy wants it."""
    law, params = LAWS["integral"]
    err = _steady(law, params.replace(error="action"), adapt=True)
    np.testing.assert_allclose(err, np.broadcast_to(np.abs(plant.PHI0), err.shape), rtol=0.05)
    assert np.all(err > pd_error)
    derr = _steady(dob, LAWS["dob"][1].replace(nominal_load=False), adapt=True)  # the plain DOB too
    np.testing.assert_allclose(derr, np.broadcast_to(np.abs(plant.PHI0), derr.shape), rtol=0.05)


@pytest.mark.parametrize("name", ["integral", "dob"])
def test_jit_equals_eager_and_vmap_equals_loop(name):
    law, params = LAWS[name]
    a, q_ref, q, qd, tau_m, stance = _inputs(2)

    def run(p):
        s = law.init(p, N)
        taus = []
        for _ in range(3):
            s, tau = law.step(p, s, a, q_ref, q, qd, tau_m, stance)
            taus.append(tau)
        return jnp.stack(taus)

    eager = run(params)
    np.testing.assert_allclose(np.asarray(jax.jit(run)(params)), np.asarray(eager), rtol=1e-6, atol=1e-5)
    field = {"integral": "ki", "dob": "cutoff"}[name]
    grid = jnp.array([10.0, 50.0, 200.0])
    batched = params.replace(**{field: grid})
    out = jax.jit(jax.vmap(run, in_axes=(pytree_params.vmap_axes(batched, field),)))(batched)
    for i, g in enumerate(np.asarray(grid)):
        np.testing.assert_allclose(np.asarray(out[i]), np.asarray(run(params.replace(**{field: float(g)}))), rtol=1e-5, atol=1e-4)


def test_bad_settings_are_one_line_errors_and_unflatten_does_not_validate():
    with pytest.raises(ValueError, match=r"^Params.ki=-1.0: must be > 0$"):
        integral.Params(ki=-1.0)
    with pytest.raises(ValueError, match=r"^Params.error='q': must be one of"):
        integral.Params(error="q")
    with pytest.raises(ValueError, match=r"cutoff \* dt must be <= 1"):
        dob.Params(cutoff=2000.0)
    with pytest.raises(ValueError, match=r"^Params.tau_limit=0.0: must be > 0 or None$"):
        dob.Params(tau_limit=0.0)
    for p in (integral.Params(), dob.Params(tau_limit=33.5)):
        leaves, treedef = jax.tree_util.tree_flatten(p)
        rebuilt = jax.tree_util.tree_unflatten(treedef, [np.full((2, 3), -1.0)] * len(leaves))  # [D, N], invalid
        assert rebuilt.kp.shape == (2, 3)
