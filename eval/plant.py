"""The controller on a toy plant: decoupled joints with an unknown constant disturbance torque.

A demo and sanity check of Eq. (9)-(15) that needs no robot or policy: each joint is a unit
inertia, qdd = tau + tau_env + d, integrated at 1 kHz. tau_env = -Kp phi0 is the nominal load a
trained policy balances by holding a = q_r + phi0 (so under PD with d = 0 the joint rests at q_r);
d is a disturbance the policy never saw. PD settles at q_r + d / Kp; RL2AC learns K_hat phi = -d.
Batched with vmap over disturbances, one jitted call.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rl2ac_jax import controller as C

Q_R = np.array([0.1, 0.8, -1.5])  # hip, thigh, calf of one leg (rad)
PHI0 = np.array([0.4, -0.3, 0.35])  # a - q_r the nominal policy holds (rad)


def rollout(params, d: jax.Array, adapt: bool, seconds: float, law=C, strength=1.0):
    """One plant under disturbance d [3]; returns (q - q_r [T, 3], tau_comp [T, 3], k_hat [T, ...]).

    law: a 1 kHz law module with the controller's API (rl2ac_jax.controller, .integral, .dob)
    and `params` its Params; laws without a K_hat report tau_comp in its place.
    strength: the motor delivers strength * tau (Table II's motor strength factor) and measures
    it, so the prediction error eps of Eq. (11) is nonzero (1: eps = 0, kappa has no effect)."""
    a, q_r, phi0 = jnp.asarray(Q_R + PHI0), jnp.asarray(Q_R), jnp.asarray(PHI0)
    stance = jnp.full(3, 1.0 if adapt else 0.0)

    def body(carry, _):
        q, qd, state, tau_meas = carry
        state, tau = law.step(params, state, a, q_r, q, qd, tau_meas, stance)
        tau = strength * tau  # delivered and measured
        qd = qd + params.dt * (tau - params.kp * phi0 + d)
        q = q + params.dt * qd
        return (q, qd, state, tau), (q - q_r, state.tau_comp, getattr(state, "k_hat", state.tau_comp))

    carry = (q_r, jnp.zeros_like(q_r), law.init(params, 3), jnp.zeros_like(q_r))
    return jax.lax.scan(body, carry, None, int(round(seconds / params.dt)))[1]


def run(disturbances: np.ndarray, seconds: float = 5.0, variant: str = "diagonal") -> dict:
    """PD vs RL2AC for a batch of disturbances [B, 3]; returns traces and steady-state errors."""
    params = C.Params(kp=20.0, kd=2.0, kappa=1.0, lambda0=3.0, k0=50.0, gamma0=5.0, variant=variant)
    d = jnp.asarray(disturbances, jnp.float32)
    out = {}
    for mode, adapt in (("baseline", False), ("proposed", True)):
        fn = jax.jit(jax.vmap(lambda di: rollout(params, di, adapt, seconds)))
        err, comp, k_hat = (np.asarray(x) for x in fn(d))
        out[mode] = {"err": err, "comp": comp, "k_hat": k_hat, "steady_err": np.abs(err[:, -500:]).mean(1)}
    return out
