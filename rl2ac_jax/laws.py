"""The 1 kHz laws as objects: what the env runs between the policy and the motors.

A `Law` bundles a module's Params / init / step (all with `rl2ac_jax.controller.step`'s API:
step(params, state, a, q_ref, q, qd, tau_measured, stance) -> (state, tau)) with the two facts
the env needs: whether the action carries the CENet's q_ref (action [24] = [a, q_r - q_default])
and whether the law is stance-gated (the env passes stance = foot contact x adapt, else adapt on
every joint). Adding a compensator means adding its module and one line to `LAWS`.

    "pd"            Eq. (2), stateless; action [12], q_ref = a
    "rl2ac"         Eq. (9)-(15), rl2ac_jax/controller.py
    "rl2ac_ungated" the same law adapting and compensating on every joint, stance or swing
    "integral"      rl2ac_jax/integral.py
    "integral_now"  the same, its error referenced to the CENet's reference for now (reference.py),
                    its integral decaying in swing (swing_leak 20 /s)
    "dob"           rl2ac_jax/dob.py
    "dob_now"       the same, the policy's load referenced to the reference for now

RL2AC's other ablations are settings, not laws: no composite term (kappa = 0), no forgetting
(lambda0 = 0), the full 12 x 12 variant (Params.variant = "full").
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct

from rl2ac_jax import controller, dob, integral, pytree_params


@dataclasses.dataclass(frozen=True)
class PDParams:
    """Eq. (2)'s gains; tau_limit is accepted (and ignored: the actuator clips) for a uniform API."""

    kp: Any = 20.0
    kd: Any = 0.5
    tau_limit: Any = None

    def __post_init__(self):
        pytree_params.check(self, positive=("kp", "kd"), optional_positive=("tau_limit",))


pytree_params.register(PDParams, ("kp", "kd", "tau_limit"))


@struct.dataclass
class PDState:
    tau_prev: jax.Array  # [n]
    tau_comp: jax.Array  # [n], always 0


def pd_init(params: PDParams, num_joints: int) -> PDState:
    zeros = jnp.zeros((num_joints,), jnp.float32)
    return PDState(tau_prev=zeros, tau_comp=zeros)


def pd_step(params: PDParams, state: PDState, action, q_ref, q, qd, tau_measured, stance):
    """Eq. (2): tau = Kp (a - q) - Kd qd (q_ref, tau_measured and stance unused)."""
    tau = controller.pd_torque(params.kp, params.kd, action, q, qd)
    return state.replace(tau_prev=tau), tau


@dataclasses.dataclass(frozen=True)
class Law:
    name: str
    params: type  # the Params class; Params(kp=, kd=, tau_limit=, **settings)
    init: Callable
    step: Callable
    uses_q_ref: bool = True  # action [24] = [a, q_r - q_default]; False: action [12], q_ref = a
    gated: bool = True  # stance = foot contact x adapt; False: adapt on every joint
    needs_stance: bool = True  # False (PD): the env skips the contact test
    static: tuple = ()  # ((field, value), ...): static settings this law fixes on its Params
    defaults: tuple = ()  # ((field, value), ...): numeric defaults of this law (settings override them)

    def make_params(self, kp, kd, tau_limit=None, variant: str = "diagonal", **settings):
        """This law's Params with the env's gains; `variant` only for the RL2AC laws."""
        if self.params is controller.Params:
            settings = {"variant": variant, **settings}
        settings = {**dict(self.defaults), **dict(self.static), **settings}
        return self.params(kp=kp, kd=kd, tau_limit=tau_limit, **settings)


# 1/s: integral_now's integral decays in swing with a 50 ms time constant; held, the last stance's
# integral met the next touchdown and added 5% to the undisturbed speed (RESULTS.md, compensators)
INTEGRAL_NOW_SWING_LEAK = 20.0

LAWS = {
    "pd": Law("pd", PDParams, pd_init, pd_step, uses_q_ref=False, needs_stance=False),
    "rl2ac": Law("rl2ac", controller.Params, controller.init, controller.step),
    "rl2ac_ungated": Law("rl2ac_ungated", controller.Params, controller.init, controller.step, gated=False),
    "integral": Law("integral", integral.Params, integral.init, integral.step),
    "integral_now": Law("integral_now", integral.Params, integral.init, integral.step, static=(("error", "q_ref_now"),),
                        defaults=(("swing_leak", INTEGRAL_NOW_SWING_LEAK),)),
    "dob": Law("dob", dob.Params, dob.init, dob.step),
    "dob_now": Law("dob_now", dob.Params, dob.init, dob.step, static=(("reference", "now"),)),
}
NAMES = tuple(LAWS)


def get(name: str) -> Law:
    if name not in LAWS:
        raise ValueError(f"unknown law {name!r}; choose from {NAMES}")
    return LAWS[name]
