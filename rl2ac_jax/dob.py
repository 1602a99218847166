"""A joint-space disturbance observer (DOB), the classical alternative to RL2AC.

One call of :func:`step` is one 1 kHz substep for one robot, with the controller's API
(`rl2ac_jax.controller.step`'s arguments and return). Per joint, with a nominal inertia J_n:

    tau_o  = tau_measured - Kp phi,  phi = a - q_ref       (torque the policy's world would give)
    d_hat  = Q(s) (J_n s qd - tau_o),  Q(s) = w_c / (s + w_c)         (first-order low-pass)
    tau    = Kp (a - q) - Kd qd - stance d_hat

d_hat is what the measured motion needs beyond the torque the joint received and the load the
policy expects to carry. A plain DOB (`nominal_load=False`: tau_o = tau_measured) estimates the
whole external torque, gravity load included, and cancelling it moves the joints to the targets
a, away from where the policy holds them (the same reason rl2ac_jax/integral.py integrates
q_ref - q): in steady state the policy carries its load with Kp (a - q_ref) = Kp phi, so that
is subtracted and d_hat is only the part the policy never saw.

No acceleration is differentiated: with p = Q(s) (w_c J_n qd + tau_o),

    p     <- p + dt w_c (w_c J_n qd + tau_o - p)      (forward Euler, dt w_c <= 1)
    d_hat  = w_c J_n qd - p

The observer runs every substep; its estimate acts only on stance joints (a swinging leg's
"disturbance" is its own swing). J_n: the diagonal of the joint-space mass matrix at the default
pose (`envs.a1.model.nominal_inertia`).

What it does in stance. The env's measured torque is the one delivered the substep before: the
command, scaled by Table II's motor strength, less joint friction and damping. Where that is the
command itself, the loop closes through the observer and, unclipped, with E the torque the policy
expects and h = w_c dt, the compensation is exactly

    -d_hat_k = c + h sum_i (PD_{i-1} - E_i) - (1 - h) w_c J_n qd_k

integral action on the PD's torque beyond the expected one (gain w_c: for reference "q_ref",
Ki = w_c Kp on q_ref - q and a spring w_c Kd on the travel since touchdown), plus a damping
(1 - h) w_c J_n on every stance joint: 0.5-1.0 Nm s/rad on the A1 at w_c 30, 0.08-0.17 at the
env's w_c 5, against the PD's Kd 0.75 (tests/test_compensators.py checks the identity; RESULTS.md, "What slows the DOB").

`reference="now"` (law "dob_now"): the torque the policy expects is the PD's along the motion it
expects, Kp (a - r) - Kd r_dot, with r, r_dot the CENet's reference for now and its slope
(rl2ac_jax/reference.py), instead of Kp (a - q_ref). Two things differ: q_ref is 20 ms ahead, and
Kp (a - q_ref) leaves out the damping -Kd qd that a sweeping stance leg receives by design, which
the plain estimate reads as a disturbance. Measured undisturbed (RESULTS.md, compensators), this
makes the DOB less slow, not harmless; most of the rest is the damping above (with J_n x 0,
dob_now steps as often as PD and walks 0.507 m/s against PD's 0.533, with twice its tracking error).

    tau_o  = tau_measured - (Kp (a - r) - Kd r_dot)                    (reference "now")
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from rl2ac_jax import controller as C
from rl2ac_jax import pytree_params
from rl2ac_jax import reference as reference_lib

REFERENCES = ("q_ref", "now")


@dataclasses.dataclass(frozen=True)
class Params:
    """Settings; numeric fields are pytree leaves (vmap a gain grid over them).

    kp, kd: PD gains of Eq. (2). inertia: J_n, kg m^2, scalar or [n]. inertia_scale: a factor on
    J_n (>= 0; 0 leaves out the acceleration term, and with it the stance damping w_c J_n; a grid
    field, since J_n itself comes from the model). cutoff: w_c, rad/s.
    d_max: bound of |d_hat|, Nm. dt: substep, s. tau_limit: optional torque limit.
    nominal_load: subtract the policy's load Kp (a - q_ref) from the measured torque, static.
    reference: "q_ref" (default) or "now" (the PD along the reference for now, reference.py), static.
    policy_dt: the policy step, s (the ramp of reference "now").
    """

    kp: Any = 20.0
    kd: Any = 0.5
    inertia: Any = 0.05
    inertia_scale: Any = 1.0
    cutoff: Any = 30.0
    d_max: Any = 20.0
    dt: Any = 0.001
    tau_limit: Any = None
    policy_dt: Any = 0.02
    nominal_load: bool = True  # static
    reference: str = "q_ref"  # static

    def __post_init__(self):
        if self.reference not in REFERENCES:
            raise ValueError(f"Params.reference={self.reference!r}: must be one of {REFERENCES}")
        pytree_params.check(self, positive=("kp", "kd", "inertia", "cutoff", "d_max", "dt", "policy_dt"),
                            nonnegative=("inertia_scale",), optional_positive=("tau_limit",))
        c, dt = pytree_params.concrete(self.cutoff), pytree_params.concrete(self.dt)
        if c is not None and dt is not None and not (c * dt <= 1.0).all():
            raise ValueError(f"Params.cutoff={self.cutoff!r}: cutoff * dt must be <= 1 (forward Euler)")


pytree_params.register(Params, ("kp", "kd", "inertia", "inertia_scale", "cutoff", "d_max", "dt", "tau_limit",
                                "policy_dt"),
                       ("nominal_load", "reference"))


@struct.dataclass
class State:
    """p: the observer's filter state [n]; d_hat: the estimate [n]; tau_prev: last command [n];
    tau_comp: the compensation -stance d_hat of the last substep [n]; ref: the reference for now
    (reference.State; used by reference "now")."""

    p: jax.Array
    d_hat: jax.Array
    tau_prev: jax.Array
    tau_comp: jax.Array
    ref: reference_lib.State


def init(params: Params, num_joints: int) -> State:
    zeros = jnp.zeros((num_joints,), jnp.float32)
    return State(p=zeros, d_hat=zeros, tau_prev=zeros, tau_comp=zeros, ref=reference_lib.init(num_joints))


def step(params: Params, state: State, action, q_ref, q, qd, tau_measured, stance):
    """One substep (all [n]): update the observer with the last substep's measured torque, then
    command PD minus the stance-gated estimate."""
    w, jn = params.cutoff, params.inertia_scale * params.inertia
    ref = state.ref
    if params.reference == "now":
        ref, r, r_dot = reference_lib.now(ref, q_ref, q, params.dt, params.policy_dt)
        expected = C.pd_torque(params.kp, params.kd, action, r, r_dot)  # the PD along the expected motion
    else:
        expected = params.kp * (action - q_ref)
    tau_o = tau_measured - expected if params.nominal_load else tau_measured
    p = state.p + params.dt * w * (w * jn * qd + tau_o - state.p)
    d_hat = jnp.clip(w * jn * qd - p, -params.d_max, params.d_max)
    tau_comp = -stance * d_hat
    tau = tau_comp + C.pd_torque(params.kp, params.kd, action, q, qd)
    if params.tau_limit is not None:
        tau = jnp.clip(tau, -params.tau_limit, params.tau_limit)
    return State(p=p, d_hat=d_hat, tau_prev=tau, tau_comp=tau_comp, ref=ref), tau
