"""Tests of rl2ac_jax.controller (Eq. 9-15). Pure JAX on the CPU, seconds each."""

import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from rl2ac_jax import controller as C

N = 12
VARIANTS = ["diagonal", "full"]


def _inputs(key, n=N, scale=1.0):
    ks = jax.random.split(key, 7)
    a = scale * jax.random.normal(ks[0], (n,))
    q_ref = a + 0.3 * scale * jax.random.normal(ks[1], (n,))
    q = q_ref + 0.1 * scale * jax.random.normal(ks[2], (n,))
    qd = scale * jax.random.normal(ks[3], (n,))
    tau_m = 5.0 * scale * jax.random.normal(ks[4], (n,))
    stance = (jax.random.uniform(ks[5], (n,)) > 0.5).astype(jnp.float32)
    return a, q_ref, q, qd, tau_m, stance


# --- Eq. (15): with K_hat = 0 and no stance, RL2AC is exactly the PD law of Eq. (2). ---------


@pytest.mark.parametrize("variant", VARIANTS)
def test_zero_gain_no_stance_is_exactly_pd(variant):
    p = C.Params(kp=20.0, kd=0.5, kappa=3.0, variant=variant)
    state = C.init(p, N)
    a, q_ref, q, qd, tau_m, _ = _inputs(jax.random.PRNGKey(0))
    stance = jnp.zeros(N)
    for _ in range(3):  # Gamma changes, K_hat stays 0 outside stance
        state, tau = C.step(p, state, a, q_ref, q, qd, tau_m, stance)
        np.testing.assert_array_equal(np.asarray(tau), np.asarray(C.pd_torque(20.0, 0.5, a, q, qd)))
    np.testing.assert_array_equal(np.asarray(state.k_hat), 0.0)


def test_pd_torque_by_hand():
    # Kp (a - q) - Kd qd = 20 * (0.5 - 0.2) - 0.5 * 2.0 = 6 - 1 = 5
    tau = C.pd_torque(20.0, 0.5, jnp.array([0.5]), jnp.array([0.2]), jnp.array([2.0]))
    np.testing.assert_allclose(np.asarray(tau), [5.0], rtol=1e-6)


def test_one_step_by_hand_diagonal():
    # One joint, stance. gamma0 = 2, lambda0 = 1, k0 = 20, dt = 1e-3, kp = 20, kd = 0.5:
    # lambda = 1 * (1 - 2/20) = 0.9, c = 1 - 0.0009 = 0.9991, phi = a - q_ref = 0.2
    # Gamma' = 2 / (0.9991 + 1e-3 * 0.04 * 2) = 2 / 0.99918
    # s = qd - 40 (q_ref - q) = 1 - 40 * (0.3 - 0.25) = -1 ; eps = 3 - 0 = 3 ; kappa = 0.5
    # K' = 0 - 1e-3 * Gamma' * 0.2 * (-1 + 1.5) = -1e-4 Gamma'
    # tau = K' * 0.2 + 20 * (0.5 - 0.25) - 0.5 * 1 = 0.2 K' + 4.5
    p = C.Params(kp=20.0, kd=0.5, kappa=0.5, lambda0=1.0, k0=20.0, gamma0=2.0)
    state = C.init(p, 1)
    one = lambda x: jnp.array([x])  # noqa: E731
    state, tau = C.step(p, state, one(0.5), one(0.3), one(0.25), one(1.0), one(3.0), one(1.0))
    g = 2.0 / 0.99918
    np.testing.assert_allclose(np.asarray(state.gamma), [g], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(state.k_hat), [-1e-4 * g], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(tau), [0.2 * -1e-4 * g + 4.5], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(state.tau_prev), np.asarray(tau))


def test_full_gamma_is_the_information_form_update():
    # Sherman-Morrison inside update_gamma must equal inverting c P + dt phi phi^T directly.
    p = C.Params(lambda0=50.0, k0=20.0, gamma0=0.5, variant="full")
    rng = np.random.default_rng(0)
    gamma = C.init(p, N).gamma
    for _ in range(20):
        phi = jnp.asarray(rng.normal(size=N) * 3.0, jnp.float32)
        lam = float(C.forgetting_rate(p, gamma))
        P = np.linalg.inv(np.asarray(gamma, np.float64))
        expected = np.linalg.inv((1 - 1e-3 * lam) * P + 1e-3 * np.outer(phi, phi))
        gamma = C.update_gamma(p, gamma, phi)
        np.testing.assert_allclose(np.asarray(gamma), expected, rtol=2e-4, atol=1e-5)


# --- BGF guarantee (Eq. 13-14): Gamma stays SPD with norm <= k0. -------------------------------


def _excitation(seed, steps, burst, zero_frac):
    """phi sequences: stretches of phi = 0, bursts of large phi, and moderate noise."""
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(steps, N)) * 0.3
    seg = rng.integers(0, 3, size=steps // 100)
    mode = np.repeat(seg, 100)[:steps]
    phi[mode == 0] = 0.0  # no excitation: Gamma must grow to k0 and stop there
    burst_rows = mode == 1
    phi[burst_rows] *= burst / 0.3
    if zero_frac > 0.5:
        phi[: steps // 2] = 0.0
    return phi.astype(np.float32)


@functools.lru_cache(maxsize=None)
def _gamma_rollout(variant):
    def run(p, phis, key):
        state = C.init(p, N)
        a, q_ref, q, qd, tau_m, stance = _inputs(key)

        def body(state, phi):
            state, _ = C.step(p, state, q_ref + phi, q_ref, q, qd, tau_m, stance)
            return state, state.gamma

        return jax.lax.scan(body, state, phis)[1]

    return jax.jit(run)


@settings(max_examples=12, deadline=None)
@given(
    variant=st.sampled_from(VARIANTS),
    seed=st.integers(0, 2**16),
    lambda0=st.floats(0.0, 1000.0),
    k0=st.floats(0.5, 200.0),
    gamma_frac=st.floats(0.01, 0.99),
    burst=st.floats(0.0, 100.0),
    zero_frac=st.floats(0.0, 1.0),
)
# Found by hypothesis: dt lambda0 = 1 made 1 - dt lambda lose precision and Gamma pass k0.
@example(variant="diagonal", seed=0, lambda0=1000.0, k0=91.46875, gamma_frac=0.5, burst=17.0, zero_frac=0.0)
@example(variant="full", seed=0, lambda0=1000.0, k0=91.46875, gamma_frac=0.5, burst=17.0, zero_frac=0.0)
def test_bgf_gamma_stays_spd_and_bounded(variant, seed, lambda0, k0, gamma_frac, burst, zero_frac):
    # Scalar gamma0: Gamma0 = gamma0 * I, whose norm is gamma0 (diagonal) or gamma0 sqrt(N) (full).
    gamma0 = gamma_frac * k0 / (np.sqrt(N) if variant == "full" else 1.0)
    p = C.Params(lambda0=lambda0, k0=k0, gamma0=gamma0, variant=variant)
    phis = _excitation(seed, 2000, burst, zero_frac)
    gammas = np.asarray(_gamma_rollout(variant)(p, jnp.asarray(phis), jax.random.PRNGKey(seed)))
    assert np.all(np.isfinite(gammas))
    if variant == "diagonal":
        assert np.all(gammas > 0)
        assert np.all(gammas <= k0 * (1 + 1e-5))
    else:
        np.testing.assert_allclose(gammas, np.swapaxes(gammas, 1, 2), atol=1e-6 * k0)
        eig = np.linalg.eigvalsh(gammas.astype(np.float64))  # [T, N]
        assert eig.min() > 0, f"Gamma lost definiteness: min eigenvalue {eig.min()}"
        assert eig.max() <= k0 * (1 + 1e-5)  # spectral norm
        assert np.linalg.norm(gammas, axis=(1, 2)).max() <= k0 * (1 + 1e-5)  # Frobenius


@pytest.mark.parametrize("variant", VARIANTS)
def test_gamma_grows_to_k0_without_excitation(variant):
    # phi = 0: P decays as (1 - dt lambda) P, so |Gamma| rises toward k0 and must not pass it.
    gamma0 = 1.0
    p = C.Params(lambda0=1.0, k0=20.0, gamma0=gamma0, variant=variant)
    phis = np.zeros((20000, N), np.float32)
    gammas = np.asarray(_gamma_rollout(variant)(p, jnp.asarray(phis), jax.random.PRNGKey(0)))
    norm = np.abs(gammas) if variant == "diagonal" else np.linalg.norm(gammas, axis=(1, 2))
    assert norm.max() <= 20.0 * (1 + 1e-5)
    assert norm[-1].min() > 0.9 * 20.0 if variant == "full" else norm[-1].min() > 15.0


# --- Convergence on a disturbed plant written here in plain JAX. ---------------------------------
#
# Three decoupled unit-inertia joints, 1 ms Euler steps: qdd = tau + tau_env + d.
# tau_env = -Kp phi0 is the nominal load the policy learned to balance (a = q_r + phi0 puts the
# PD equilibrium exactly at q_r); d is an unknown constant disturbance torque. Under PD the joints
# settle at q_r + d / Kp. RL2AC must find K_hat phi -> -d and bring q back to q_r.

KP, KD = 20.0, 2.0
Q_R = jnp.array([0.1, 0.8, -1.5])
PHI0 = jnp.array([0.4, -0.3, 0.35])
D = jnp.array([3.0, -2.0, 4.0])


def _plant_run(variant, adapt, seconds=5.0):
    p = C.Params(kp=KP, kd=KD, kappa=1.0, lambda0=3.0, k0=50.0, gamma0=5.0, variant=variant)
    a = Q_R + PHI0
    stance = jnp.ones(3) if adapt else jnp.zeros(3)

    def body(carry, _):
        q, qd, state, tau_meas = carry
        state, tau = C.step(p, state, a, Q_R, q, qd, tau_meas, stance)
        qdd = tau - KP * PHI0 + D
        qd = qd + 1e-3 * qdd
        q = q + 1e-3 * qd
        return (q, qd, state, tau), (q - Q_R, state.tau_comp)

    carry0 = (Q_R, jnp.zeros(3), C.init(p, 3), jnp.zeros(3))
    _, (err, comp) = jax.lax.scan(body, carry0, None, int(seconds * 1000))
    return jnp.abs(err[-500:]).mean(0), comp[-500:].mean(0)


@pytest.mark.parametrize("variant", VARIANTS)
def test_rl2ac_removes_steady_error_of_constant_disturbance(variant):
    err_pd, _ = map(np.asarray, jax.jit(functools.partial(_plant_run, variant, False))())
    err_ac, comp = map(np.asarray, jax.jit(functools.partial(_plant_run, variant, True))())
    np.testing.assert_allclose(err_pd, np.abs(np.asarray(D)) / KP, rtol=0.02)  # PD: d / Kp
    assert np.all(err_ac < err_pd / 5.0), (err_ac, err_pd)
    # The compensation approaches -d (the disturbance it cancels).
    np.testing.assert_allclose(comp, -np.asarray(D), rtol=0.2)


# --- Robustness of the numbers. ------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
def test_no_nan_or_inf_for_extreme_finite_inputs(variant):
    p = C.Params(kappa=25.0, lambda0=1000.0, k0=20.0, gamma0=0.5, variant=variant)
    state = C.init(p, N)
    key = jax.random.PRNGKey(1)
    step = jax.jit(functools.partial(C.step, p))
    for i, scale in enumerate([1e-30, 1e3, 1e4, 0.0, 1e4]):
        a, q_ref, q, qd, tau_m, stance = _inputs(jax.random.fold_in(key, i), scale=scale)
        for _ in range(50):
            state, tau = step(state, a, q_ref, q, qd, tau_m, jnp.ones(N))
            leaves = jax.tree_util.tree_leaves((state, tau))
            assert all(bool(jnp.all(jnp.isfinite(x))) for x in leaves), (scale, state)


def test_tau_limit_clips_the_command_and_stops_windup():
    # Saturation alone must not drive K_hat: the actuator delivers exactly the clipped command.
    p = C.Params(kp=20.0, kd=0.5, kappa=25.0, tau_limit=5.0, k_hat_max=None)
    state = C.init(p, N)
    a, q_ref, q, qd, _, _ = _inputs(jax.random.PRNGKey(6), scale=3.0)
    tau_meas = jnp.zeros(N)
    for _ in range(300):
        state, tau = C.step(p, state, a, q_ref, q, qd, tau_meas, jnp.ones(N))
        assert float(jnp.max(jnp.abs(tau))) <= 5.0
        tau_meas = tau  # ideal actuator: eps = 0 after the first substep
    s = qd - (20.0 / 0.5) * (q_ref - q)
    # Only the s-term adapts: K_hat after 300 substeps is bounded by the s-term's integral.
    assert float(jnp.max(jnp.abs(state.k_hat))) < 0.3 * 20.0 * float(jnp.max(jnp.abs(s)))


@pytest.mark.parametrize("variant", VARIANTS)
def test_sigma_leaks_k_hat_by_one_minus_dt_sigma_per_substep(variant):
    """sigma-modification: K_hat' = (1 - dt sigma) K_hat - dt Gamma phi (s + kappa eps)^T. With
    phi = 0 the adaptive term is 0 and K_hat decays geometrically; sigma = 0 keeps it (Eq. 12)."""
    p = C.Params(kappa=1.2, sigma=50.0, variant=variant)
    k0 = jnp.full((N,) if variant == "diagonal" else (N, N), 2.0)
    state = C.init(p, N).replace(k_hat=k0)
    a, _, q, qd, tau_m, _ = _inputs(jax.random.PRNGKey(3))
    for _ in range(10):
        state, _ = C.step(p, state, a, a, q, qd, tau_m, jnp.ones(N))  # q_ref = a: phi = 0
    np.testing.assert_allclose(np.asarray(state.k_hat), 2.0 * (1 - 1e-3 * 50.0) ** 10, rtol=1e-5)
    kept = C.init(p.replace(sigma=0.0), N).replace(k_hat=k0)
    kept, _ = C.step(p.replace(sigma=0.0), kept, a, a, q, qd, tau_m, jnp.ones(N))
    np.testing.assert_array_equal(np.asarray(kept.k_hat), np.asarray(k0))
    # with phi != 0 the leak adds to Eq. (12)'s step, the same step as without it
    a, q_ref, q, qd, tau_m, stance = _inputs(jax.random.PRNGKey(4))
    s0 = C.init(p, N).replace(k_hat=k0)
    with_leak, _ = C.step(p, s0, a, q_ref, q, qd, tau_m, stance)
    without, _ = C.step(p.replace(sigma=0.0), s0, a, q_ref, q, qd, tau_m, stance)
    np.testing.assert_allclose(np.asarray(with_leak.k_hat), np.asarray(without.k_hat) - 1e-3 * 50.0 * np.asarray(k0),
                               rtol=1e-5, atol=1e-6)


def test_k_hat_projection_bounds_the_gain():
    p = C.Params(kappa=25.0, k_hat_max=3.0)
    state = C.init(p, N)
    a, q_ref, q, qd, _, _ = _inputs(jax.random.PRNGKey(2))
    for _ in range(200):
        state, _ = C.step(p, state, a, q_ref, q, qd, jnp.full(N, 100.0), jnp.ones(N))
    assert float(jnp.max(jnp.abs(state.k_hat))) == pytest.approx(3.0)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(kp=0.0), "kp"),
        (dict(kp=jnp.array([20.0] * 11 + [-1.0])), "kp"),
        (dict(kd=-0.5), "kd"),
        (dict(kappa=-1.0), "kappa"),
        (dict(lambda0=-1.0), "lambda0"),
        (dict(k0=0.0), "k0"),
        (dict(gamma0=0.0), "gamma0"),
        (dict(gamma0=25.0, k0=20.0), "gamma0"),
        (dict(gamma0=-np.eye(3)), "gamma0"),
        (dict(dt=0.0), "dt"),
        (dict(lambda0=2000.0, dt=1e-3), "lambda0"),
        (dict(variant="tridiagonal"), "variant"),
        (dict(k_hat_max=-1.0), "k_hat_max"),
        (dict(tau_limit=0.0), "tau_limit"),
        (dict(sigma=-0.1), "sigma"),
        (dict(sigma=2000.0, dt=1e-3), "sigma"),
    ],
)
def test_invalid_params_raise(kwargs, field):
    with pytest.raises(ValueError, match=rf"Params\.{field}"):
        C.Params(**kwargs)


def test_full_variant_rejects_gamma0_whose_frobenius_norm_reaches_k0():
    p = C.Params(gamma0=10.0, k0=20.0, variant="full")  # 10 sqrt(12) = 34.6 >= 20
    with pytest.raises(ValueError, match="gamma0"):
        C.init(p, N)


# --- jit / vmap / scan. --------------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
def test_jit_equals_eager(variant):
    p = C.Params(kappa=2.0, variant=variant)
    state = C.init(p, N)
    inputs = _inputs(jax.random.PRNGKey(3))
    step_jit = jax.jit(C.step)
    s_e, s_j = state, state
    for _ in range(5):
        s_e, tau_e = C.step(p, s_e, *inputs)
        s_j, tau_j = step_jit(p, s_j, *inputs)
    chex.assert_trees_all_close((s_e, tau_e), (s_j, tau_j), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("variant", VARIANTS)
def test_vmap_over_robots_equals_loop(variant):
    p = C.Params(kappa=2.0, variant=variant)
    B = 6
    keys = jax.random.split(jax.random.PRNGKey(4), B)
    inputs = jax.vmap(_inputs)(keys)  # each [B, N]
    states = jax.vmap(lambda _: C.init(p, N))(jnp.arange(B))
    out_states, out_tau = jax.jit(jax.vmap(C.step, in_axes=(None, 0, 0, 0, 0, 0, 0, 0)))(
        p, states, *inputs
    )
    for b in range(B):
        s_b, tau_b = C.step(p, C.init(p, N), *[x[b] for x in inputs])
        chex.assert_trees_all_close(
            (s_b, tau_b), jax.tree_util.tree_map(lambda x: x[b], (out_states, out_tau)), rtol=1e-5, atol=1e-6
        )


def test_vmap_over_params_equals_loop():
    kappas = jnp.array([0.0, 1.2, 4.5, 25.0])
    lambdas = jnp.array([0.5, 1.0, 3.0, 10.0])
    params = C.Params(kappa=kappas, lambda0=lambdas)  # a sweep: one Params, batched leaves
    axes = C.vmap_axes(params, "kappa", "lambda0")
    inputs = _inputs(jax.random.PRNGKey(5))

    def run(p):
        state = C.init(p, N)
        state, _ = jax.lax.scan(lambda s, _: (C.step(p, s, *inputs)[0], None), state, None, 30)
        return state

    batched = jax.jit(jax.vmap(run, in_axes=(axes,)))(params)
    for i in range(4):
        single = run(C.Params(kappa=float(kappas[i]), lambda0=float(lambdas[i])))
        chex.assert_trees_all_close(single, jax.tree_util.tree_map(lambda x: x[i], batched), rtol=1e-5, atol=1e-6)
