"""Integral action: the textbook alternative to RL2AC's adaptive compensation.

One call of :func:`step` is one 1 kHz substep for one robot, with the controller's API
(`rl2ac_jax.controller.step`'s arguments and return):

    e      = q_ref - q          (error = "q_ref", default)   or   a - q   (error = "action")
             or r - q, r the CENet's reference for now (error = "q_ref_now", rl2ac_jax/reference.py)
    rho    = 1 - (1 - exp(-dt mu)) (1 - stance)   (1 in stance; exp(-dt mu) in swing; mu = swing_leak)
    xi    <- clip(rho xi + dt stance e, -tau_i_max / Ki, tau_i_max / Ki)    (stance-gated, anti-windup)
    tau    = Kp (a - q) - Kd qd + stance Ki xi

The integral runs and acts only in stance (a swinging leg has no load to learn and its tracking
error is the swing itself). In swing it is held (`swing_leak` mu = 0) or decays at the rate mu
(time constant 1 / mu): a held integral is the last stance's error, applied unchanged at the next
touchdown, where the leg is somewhere else in its cycle. The clamp is the anti-windup: the integral
term never exceeds tau_i_max in magnitude, so a saturated or unreachable target cannot wind it up.

Why `error="q_ref"` is the default, not the a - q of the plain PI law: a trained policy holds its
targets a away from where it wants the joints, so that Kp (a - q) carries the load it was
trained with (the A1 standing holds a - q ~ 0.13 rad on its calves at Kp 30). Integrating a - q
drives that deliberate offset to zero and fights the policy. The CENet's q_ref is where the
policy expects the joint to be next (the reference RL2AC's Eq. 10 tracks), so q_ref - q is
zero in the conditions the policy knows and nonzero only under a disturbance it does not. On the
toy plant (eval/plant.py) this is the difference between removing the disturbance and moving
the joint to a (tests/test_compensators.py).

`error="q_ref_now"` (law "integral_now"): q_r is the prediction for the *next* policy step, 20 ms
ahead, so on a stance leg q_r - q is biased in the direction of travel even undisturbed; this
compares q with the straight line between the last two predictions instead (reference.py). Its
default swing_leak is 20 /s, a 50 ms time constant (rl2ac_jax/laws.py): held, the integral
carried from one stance to the next still added 5% to the undisturbed speed (RESULTS.md,
compensators).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from rl2ac_jax import controller as C
from rl2ac_jax import pytree_params
from rl2ac_jax import reference

ERRORS = ("q_ref", "action", "q_ref_now")


@dataclasses.dataclass(frozen=True)
class Params:
    """Settings; numeric fields are pytree leaves (vmap a gain grid over them).

    kp, kd: PD gains of Eq. (2). ki: integral gain, Nm / (rad s). tau_i_max: anti-windup bound
    of |Ki xi|, Nm. dt: substep, s. tau_limit: optional torque limit of the command.
    error: "q_ref" (q_ref - q, default), "action" (a - q) or "q_ref_now" (r - q, r the reference
    for now between the last two q_ref, reference.py), static. policy_dt: the policy step, s
    (the ramp of "q_ref_now"; the env checks it against its own). swing_leak: the integral's
    decay rate in swing, 1/s (0: held).
    """

    kp: Any = 20.0
    kd: Any = 0.5
    ki: Any = 100.0
    tau_i_max: Any = 10.0
    dt: Any = 0.001
    tau_limit: Any = None
    policy_dt: Any = 0.02
    swing_leak: Any = 0.0
    error: str = "q_ref"  # static

    def __post_init__(self):
        if self.error not in ERRORS:
            raise ValueError(f"Params.error={self.error!r}: must be one of {ERRORS}")
        pytree_params.check(self, positive=("kp", "kd", "ki", "tau_i_max", "dt", "policy_dt"),
                            nonnegative=("swing_leak",), optional_positive=("tau_limit",))


pytree_params.register(Params, ("kp", "kd", "ki", "tau_i_max", "dt", "tau_limit", "policy_dt", "swing_leak"), ("error",))


@struct.dataclass
class State:
    """xi: the stance-gated integral of the error [n] (rad s); tau_prev: last command [n];
    tau_comp: the integral term stance Ki xi of the last substep [n]; ref: the reference for now
    (reference.State; carried whatever the error, used by "q_ref_now")."""

    xi: jax.Array
    tau_prev: jax.Array
    tau_comp: jax.Array
    ref: reference.State


def init(params: Params, num_joints: int) -> State:
    zeros = jnp.zeros((num_joints,), jnp.float32)
    return State(xi=zeros, tau_prev=zeros, tau_comp=zeros, ref=reference.init(num_joints))


def step(params: Params, state: State, action, q_ref, q, qd, tau_measured, stance):
    """One substep (all [n]); tau_measured is unused (the law needs no torque sensing)."""
    del tau_measured
    ref = state.ref
    if params.error == "q_ref_now":
        ref, target, _ = reference.now(ref, q_ref, q, params.dt, params.policy_dt)
    else:
        target = q_ref if params.error == "q_ref" else action
    e = target - q
    bound = params.tau_i_max / params.ki
    rho = 1.0 - (1.0 - jnp.exp(-params.dt * params.swing_leak)) * (1.0 - stance)  # [n]
    xi = jnp.clip(rho * state.xi + params.dt * stance * e, -bound, bound)
    tau_comp = stance * params.ki * xi
    tau = tau_comp + C.pd_torque(params.kp, params.kd, action, q, qd)
    if params.tau_limit is not None:
        tau = jnp.clip(tau, -params.tau_limit, params.tau_limit)
    return State(xi=xi, tau_prev=tau, tau_comp=tau_comp, ref=ref), tau
