"""The RL2AC adaptive torque compensator (paper Section V-B, Eq. 9-15, Algorithm 1).

One call of :func:`step` is one 1 kHz substep for one robot. Per substep, with the policy's
action ``a`` and the CENet's reference ``q_ref`` (= q_r) held fixed over the policy step:

    phi     = a - q_ref                                    (regressor, Eq. 9)
    lambda  = clip(lambda0 (1 - |Gamma| / k0), 0, lambda0)  (Eq. 14)
    Gamma   : P = Gamma^-1,  P <- (1 - dt lambda) P + dt phi phi^T      (Eq. 13, information form)
    s       = qd - alpha (q_ref - q),   alpha = Kp / Kd    (Eq. 10, K_s = K_d)
    eps     = tau_measured - tau_prev                      (Eq. 11, prediction error)
    K_hat  <- (1 - dt sigma) K_hat - dt Gamma phi (s + kappa eps)^T   (Eq. 12, stance joints only;
                                                           sigma = 0 in the paper, see Params)
    tau     = stance * K_hat^T phi + Kp (a - q) - Kd qd    (Eq. 15 = Eq. 9)

The gain is stepped in information form: with c = 1 - dt lambda > 0 the new P is
c P + dt phi phi^T, an SPD matrix plus a PSD one, so Gamma stays symmetric positive definite, and
its norm cannot pass k0 because lambda -> 0 as |Gamma| -> k0 (exactly when dt lambda0 <= 1 and
|Gamma0| < k0). An Euler step on Gamma itself loses definiteness under strong excitation.

Two variants:

* ``"diagonal"``: a scalar K_hat_j and Gamma_j per joint (the per-joint gains the paper plots,
  Fig. 8, 14, 16); |Gamma_j| is the joint's own Gamma, so lambda is per joint.
* ``"full"``: K_hat and Gamma are [n, n], as Eq. 12-13 are written. Gamma is carried directly and
  stepped by the Sherman-Morrison form of the information update (O(n^2), no inverse), then
  symmetrised. |Gamma| in Eq. 14 is the Frobenius norm: it bounds the spectral norm from above
  and the Loewner argument above holds for it, so |Gamma|_2 <= |Gamma|_F <= k0 is guaranteed at
  O(n^2) cost, with no eigendecomposition inside the 1 kHz loop.

Stance gating (Section VI-B: "the torque compensation is only activated during the stance
phase"): K_hat is adapted only for joints whose leg touches the ground, and only those joints
receive the compensation. Gamma is updated every substep, as Algorithm 1 is written.

With K_hat = 0 and stance = 0 the controller is exactly the PD controller of Eq. (2).

Pure JAX, no MuJoCo: works under jit, vmap (over robots and over Params) and lax.scan.

Example::

    params = Params(kappa=1.2, lambda0=3.0, k0=20.0)       # heavy load, Section VI-A
    state = init(params, num_joints=12)
    state, tau = step(params, state, a, q_ref, q, qd, tau_measured, stance)
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from rl2ac_jax import pytree_params

VARIANTS = ("diagonal", "full")

# The paper's controller settings per experiment (kappa, lambda0, k0). Sections VI-VII.
# Stairs (VI-A) and leg torque (VI-B) change only kappa from the heavy-load setting.
PAPER_SETTINGS = {
    "heavy_load": dict(kappa=1.2, lambda0=3.0, k0=20.0),  # Section VI-A
    "stairs_payload": dict(kappa=2.2, lambda0=3.0, k0=20.0),  # Section VI-A, "kappa = 2.2"
    "leg_torque": dict(kappa=1.2, lambda0=3.0, k0=20.0),  # Section VI-B, "kappa = 1.2"
    "lateral_torque": dict(kappa=4.5, lambda0=1.0, k0=20.0),  # Section VII-A
    "slow_motion": dict(kappa=10.0, lambda0=1.0, k0=20.0),  # Section VII-B
    "terrains": dict(kappa=25.0, lambda0=1.0, k0=20.0),  # Section VII-C
}

# Not the paper's: one setting for every disturbance over long rollouts. heavy_load's
# (kappa, lambda0, k0) with a leakage sigma = 0.3 /s, which stops Eq. (12)'s drift of k_hat and
# keeps the gain under loads, the RF-leg torque, the dumbbell and the sim-to-real gap over 10-20 s
# (RESULTS.md, "K̂ drifts"). `--rl2ac-settings robust`.
ROBUST_SETTINGS = dict(kappa=1.2, lambda0=3.0, k0=20.0, sigma=0.3)


_concrete = pytree_params.concrete


@dataclasses.dataclass(frozen=True)
class Params:
    """Controller settings. Numeric fields are pytree leaves (vmap a sweep over them).

    Validated where it is built (`Params(...)`, `.replace(...)`) with concrete values; JAX's
    unflatten (jit, vmap, scan, pmap rebuild it with tracers or batched [D, N, ...] leaves) does
    not run the checks: see `pytree_params.register`.

    kp, kd: PD gains of Eq. (2), scalar or per joint [n] (legged_gym's A1: 20, 0.5).
    kappa: weight of the prediction error in Eq. (12).
    lambda0, k0: forgetting-rate and gain bounds of Eq. (14).
    gamma0: Gamma(0): a scalar (Gamma0 = gamma0 * I), a [n] diagonal or, for "full", [n, n].
    dt: substep length in seconds (1 kHz).
    variant: "diagonal" (per-joint scalar K_hat) or "full" (12x12 K_hat), static.
    k_hat_max: projection bound on |K_hat| elementwise (None: off). The default, 1000 Nm/rad,
      is 50x the A1's Kp: it never binds in normal use and keeps K_hat finite when the
      prediction error cannot vanish (a measured torque that does not follow the command).
    sigma: leakage rate of K_hat in 1/s (sigma-modification, K_hat' = Eq. 12 - sigma K_hat; not
      in the paper, whose law is sigma = 0, the default). Eq. (12) has no term that pulls K_hat
      back, and on a walking leg phi (s + kappa eps) keeps a mean of one sign, so K_hat drifts
      for as long as a rollout lasts (RESULTS.md, "K_hat drifts"); sigma > 0 bounds it near
      that mean / sigma at the price of a small steady bias. 0 <= dt * sigma <= 1.
    tau_limit: optional symmetric torque limit applied to the command (None: unclipped).
      Set it to the actuator's limit: then eps (Eq. 11) sees only what the actuator model
      changes (motor strength, friction), not saturation, which would wind K_hat up.
    """

    kp: Any = 20.0
    kd: Any = 0.5
    kappa: Any = 1.2
    lambda0: Any = 1.0
    k0: Any = 20.0
    gamma0: Any = 1.0
    dt: Any = 0.001
    k_hat_max: Any = 1000.0
    tau_limit: Any = None
    sigma: Any = 0.0
    variant: str = "diagonal"  # static (pytree aux data)

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"Params.variant={self.variant!r}: must be one of {VARIANTS}")
        vals = {
            name: _concrete(getattr(self, name))
            for name in ("kp", "kd", "kappa", "lambda0", "k0", "gamma0", "dt", "sigma")
        }
        if any(v is None for v in vals.values()):
            return  # traced or a vmap axis spec: validated where it was built
        rules = [
            ("kp", np.all(vals["kp"] > 0), "must be > 0"),
            ("kd", np.all(vals["kd"] > 0), "must be > 0"),
            ("kappa", np.all(vals["kappa"] >= 0), "must be >= 0"),
            ("lambda0", np.all(vals["lambda0"] >= 0), "must be >= 0"),
            ("k0", np.all(vals["k0"] > 0), "must be > 0"),
            ("dt", np.all(vals["dt"] > 0), "must be > 0"),
            ("sigma", np.all(vals["sigma"] >= 0) and np.all(vals["dt"] * vals["sigma"] <= 1.0),
             "must be >= 0 with dt * sigma <= 1"),
            (
                "gamma0",
                np.all(np.isfinite(vals["gamma0"])) and np.all(vals["gamma0"] > 0)
                if vals["gamma0"].ndim < 2
                else bool(np.all(np.linalg.eigvalsh(vals["gamma0"]) > 0)),
                "must be positive (definite)",
            ),
            (
                "gamma0",
                np.all(_gamma_norm_np(vals["gamma0"]) < vals["k0"]),
                f"norm(gamma0) must be < k0 (got norm {_gamma_norm_np(vals['gamma0'])}, k0 {vals['k0']})",
            ),
            (
                "lambda0",
                np.all(vals["dt"] * vals["lambda0"] <= 1.0),
                "dt * lambda0 must be <= 1 (else the forgetting step flips the sign of P)",
            ),
        ]
        for name, ok, rule in rules:
            if not ok:
                raise ValueError(f"Params.{name}={getattr(self, name)!r}: {rule}")
        kmax = _concrete(self.k_hat_max)
        if self.k_hat_max is not None and kmax is not None and not np.all(kmax > 0):
            raise ValueError(f"Params.k_hat_max={self.k_hat_max!r}: must be > 0 or None")
        tmax = _concrete(self.tau_limit)
        if self.tau_limit is not None and tmax is not None and not np.all(tmax > 0):
            raise ValueError(f"Params.tau_limit={self.tau_limit!r}: must be > 0 or None")


NUMERIC_FIELDS = ("kp", "kd", "kappa", "lambda0", "k0", "gamma0", "dt", "k_hat_max", "tau_limit", "sigma")


pytree_params.register(Params, NUMERIC_FIELDS, ("variant",))


def vmap_axes(params: Params, *batched: str) -> Params:
    """A vmap in_axes spec for ``params``: axis 0 for the named fields, None for the rest.

    Example: p = Params(kappa=ks, lambda0=ls); jax.vmap(run, in_axes=(vmap_axes(p, "kappa", "lambda0"),))(p)
    """
    return pytree_params.vmap_axes(params, *batched)


def _gamma_norm_np(g: np.ndarray) -> np.ndarray:
    """Norm of a gamma0 as given: |scalar|, max|diag| per joint ([n]), Frobenius ([n, n])."""
    if g.ndim == 2:
        return np.linalg.norm(g)
    return np.max(np.abs(g)) if g.ndim == 1 else np.abs(g)


@struct.dataclass
class State:
    """Controller state carried through the 1 kHz scan.

    k_hat: K_hat_u, [n] (diagonal) or [n, n] (full).
    gamma: Gamma, [n] (diagonal) or [n, n] (full), symmetric positive definite.
    tau_prev: the torque commanded in the previous substep, [n] (for eps, Eq. 11).
    tau_comp: the compensation stance * K_hat^T phi of the last substep, [n] (for plots).
    """

    k_hat: jax.Array
    gamma: jax.Array
    tau_prev: jax.Array
    tau_comp: jax.Array


def init(params: Params, num_joints: int) -> State:
    """Initial state: K_hat = 0, Gamma = Gamma0, no previous torque."""
    n = num_joints
    dtype = jnp.result_type(float)  # float32; float64 under jax.enable_x64 (gradient checks)
    g0 = jnp.asarray(params.gamma0, dtype=dtype)
    if params.variant == "diagonal":
        if g0.ndim == 2:
            g0 = jnp.diagonal(g0)
        gamma = jnp.broadcast_to(g0, (n,)).astype(dtype)
        k_hat = jnp.zeros((n,), dtype)
    else:
        gamma = g0 if g0.ndim == 2 else jnp.diag(jnp.broadcast_to(g0, (n,)))
        gamma = gamma.astype(dtype)
        k_hat = jnp.zeros((n, n), dtype)
        g_np = _concrete(gamma)
        k0 = _concrete(params.k0)
        if g_np is not None and k0 is not None and np.linalg.norm(g_np) >= np.min(k0):
            raise ValueError(
                f"Params.gamma0={params.gamma0!r}: the full variant's Gamma0 has Frobenius norm "
                f"{np.linalg.norm(g_np):.3g} >= k0={params.k0}; use a smaller gamma0 "
                f"(gamma0 * sqrt({n}) < k0 for a scalar)"
            )
    zeros = jnp.zeros((n,), dtype)
    return State(k_hat=k_hat, gamma=gamma, tau_prev=zeros, tau_comp=zeros)


def pd_torque(kp, kd, action, q, qd):
    """Eq. (2): tau = Kp (a - q) - Kd qd.  All [n] (kp, kd scalar or [n])."""
    return kp * (action - q) - kd * qd


def forgetting_rate(params: Params, gamma: jax.Array) -> jax.Array:
    """Eq. (14): lambda = lambda0 (1 - |Gamma| / k0), clipped to [0, lambda0].

    Per joint ([n]) for "diagonal", a scalar (Frobenius norm) for "full".
    """
    norm = jnp.abs(gamma) if params.variant == "diagonal" else jnp.linalg.norm(gamma)
    return jnp.clip(params.lambda0 * (1.0 - norm / params.k0), 0.0, params.lambda0)


def update_gamma(params: Params, gamma: jax.Array, phi: jax.Array) -> jax.Array:
    """Eq. (13)-(14), one dt in information form: P <- (1 - dt lambda) P + dt phi phi^T, P = Gamma^-1."""
    dt = params.dt
    # c = 1 - dt lambda, written as (1 - dt lambda0) + dt lambda0 min(|Gamma| / k0, 1): the same
    # number, without the float32 cancellation of 1 - dt lambda when dt lambda0 is near 1 (there c
    # is small and its rounding error would let Gamma step past k0).
    norm = jnp.abs(gamma) if params.variant == "diagonal" else jnp.linalg.norm(gamma)
    c = (1.0 - dt * params.lambda0) + dt * params.lambda0 * jnp.minimum(norm / params.k0, 1.0)
    if params.variant == "diagonal":
        # 1 / (c / gamma + dt phi^2), written without dividing by gamma.
        return gamma / (c + dt * phi * phi * gamma)
    # Sherman-Morrison: (c P + dt phi phi^T)^-1 = (Gamma - u u^T / (c/dt + phi^T u)) / c, u = Gamma phi.
    u = gamma @ phi  # [n]
    new = (gamma - jnp.outer(u, u) / (c / dt + phi @ u)) / c
    return 0.5 * (new + new.T)


def step(
    params: Params,
    state: State,
    action: jax.Array,
    q_ref: jax.Array,
    q: jax.Array,
    qd: jax.Array,
    tau_measured: jax.Array,
    stance: jax.Array,
) -> tuple[State, jax.Array]:
    """One 1 kHz substep of RL2AC (Algorithm 1, lines 4-6) for one robot.

    Args (all [n]):
      action: the joint targets a sent by the policy (radians, absolute).
      q_ref: q_r, the CENet's estimate of the next joint positions (radians, absolute).
      q, qd: measured joint positions and velocities.
      tau_measured: the torque actually delivered in the previous substep (tau_r of Eq. 11).
      stance: 1 where that joint's leg touches the ground, else 0.
    Returns:
      (new state, tau [n]): the commanded torque of Eq. (15), clipped to tau_limit if set.
    """
    phi = action - q_ref  # Eq. (9) regressor
    gamma = update_gamma(params, state.gamma, phi)  # Eq. (13)-(14)
    alpha = params.kp / params.kd  # alpha K_d = K_p, so Eq. (9) = Eq. (15)
    s = qd - alpha * (q_ref - q)  # Eq. (10)
    eps = tau_measured - state.tau_prev  # Eq. (11)
    err = s + params.kappa * eps
    # sigma-modification (Params.sigma; 0: Eq. 12 as written). It leaks every joint's K_hat, in
    # swing too: only the adaptation term is stance-gated.
    leak = 1.0 - params.dt * params.sigma
    if params.variant == "diagonal":
        k_hat = leak * state.k_hat - params.dt * stance * gamma * phi * err  # Eq. (12), per joint
        if params.k_hat_max is not None:
            k_hat = jnp.clip(k_hat, -params.k_hat_max, params.k_hat_max)
        tau_comp = stance * k_hat * phi
    else:
        # Eq. (12): K_hat is [n_in, n_out]; output joint j adapts only in stance.
        k_hat = leak * state.k_hat - params.dt * jnp.outer(gamma @ phi, stance * err)
        if params.k_hat_max is not None:
            k_hat = jnp.clip(k_hat, -params.k_hat_max, params.k_hat_max)
        tau_comp = stance * (k_hat.T @ phi)
    tau = tau_comp + pd_torque(params.kp, params.kd, action, q, qd)  # Eq. (15)
    if params.tau_limit is not None:
        tau = jnp.clip(tau, -params.tau_limit, params.tau_limit)
    return State(k_hat=k_hat, gamma=gamma, tau_prev=tau, tau_comp=tau_comp), tau
