"""The CENet's joint reference for *now*, at 1 kHz, from its 50 Hz prediction of the next step.

The CENet's q_r head (paper, Sec. III-B) estimates the joint positions at the next policy step,
20 ms ahead. A 1 kHz law that compares q with that q_r in stance compares it with where the
stance leg will be after 20 ms more of its sweep: q_r - q carries a bias of one sign, in the
direction of travel, with no disturbance at all (RESULTS.md, "the q_r lead",
`studies/qref_lead.py`). Referenced to it, an integral of the error turns into extra propulsion.

The prediction made one policy step earlier, q_r[k-1], was for the start of step k. Within step
k the reference at time t_k + tau, when the law is handed q, is the straight line between the
two predictions,

    r(tau) = q_r[k-1] + (tau / T) (q_r[k] - q_r[k-1]),   tau = 0, dt, ..., T - dt, T = policy step,

so r heads for q_r[k], due when the step ends, and q - r is zero when the joint moves as the
policy expected; its slope r_dot = (q_r[k] - q_r[k-1]) / T is the velocity it expects. This is not in the paper (its Eq. (10) uses q_r itself); the integral law and the DOB
take it as an option (`error="q_ref_now"`, `reference="now"`).

The law sees only its per-substep arguments, so a new policy step is detected by q_r changing
(within a step the env holds it). Before the first prediction the start is the measured q.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class State:
    """q_ref_last: the q_r of the last substep [n]; q_ref_start: the prediction for the start of
    this policy step [n]; tau: seconds since it began at this substep (scalar); primed: 1 once a q_r was seen."""

    q_ref_last: jax.Array
    q_ref_start: jax.Array
    tau: jax.Array
    primed: jax.Array


def init(num_joints: int) -> State:
    zeros = jnp.zeros((num_joints,), jnp.float32)
    return State(q_ref_last=zeros, q_ref_start=zeros, tau=jnp.zeros((), jnp.float32), primed=jnp.zeros((), jnp.float32))


def now(state: State, q_ref, q, dt, policy_dt) -> tuple[State, jax.Array, jax.Array]:
    """(state, r [n], r_dot [n]): r(tau) above and its slope for this substep (q_ref, q [n];
    dt, policy_dt in s)."""
    new = jnp.any(q_ref != state.q_ref_last) | (state.primed == 0)
    start = jnp.where(new, jnp.where(state.primed > 0, state.q_ref_last, q), state.q_ref_start)
    tau = jnp.where(new, 0.0, state.tau + dt)
    frac = jnp.clip(tau / policy_dt, 0.0, 1.0)
    r = start + frac * (q_ref - start)
    r_dot = (q_ref - start) / policy_dt
    return State(q_ref_last=q_ref, q_ref_start=start, tau=tau, primed=jnp.ones_like(state.primed)), r, r_dot
