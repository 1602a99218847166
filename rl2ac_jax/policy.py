"""The deployed policy: CENet + actor from a checkpoint (paper Fig. 5, grey part).

    obs["history"] ─► CENet encoder ─► v̂_t, z_t (= μ_z), q_r
    obs["state"], v̂_t, z_t ─► actor ─► a_t (the mean; no exploration noise)
    q_ref = q_r + q_default           (the controller's reference joint position, Eq. 9)

`act(policy, obs)` is a pure function of pytrees: jit it, and vmap it over robots with
`jax.vmap(act, in_axes=(None, 0))` (or pass batched observations directly: every layer maps
over leading axes). For the env's "rl2ac" controller the env action is
`jnp.concatenate([out.action, out.q_r], -1)` [..., 24] (q_r relative to q_default).
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any, Mapping, Sequence

import jax
import jax.numpy as jnp
from brax.training.acme import running_statistics
from flax import struct

from rl2ac_jax import checkpoint_io
from rl2ac_jax.checkpoint_io import CheckpointError
from rl2ac_jax.cenet import CENet, CENetConfig, CENetOutput
from rl2ac_jax.networks import Actor, ActorCriticConfig, make_actor

# The shipped, trained policy (checkpoints/ holds it).
DEFAULT_CHECKPOINT = pathlib.Path(__file__).resolve().parent.parent / "checkpoints" / "rl2ac_a1"
# the rough-terrain policy, the default of the experiments on terrain once shipped
ROUGH_CHECKPOINT = DEFAULT_CHECKPOINT.with_name("rl2ac_a1_rough")

# Observation entries the policy reads; the normaliser's statistics are kept for these.
POLICY_OBS_KEYS = ("state", "history")
META_KEY = "policy"  # the section of the checkpoint's JSON that rebuilds the networks


@struct.dataclass
class PolicyOutput:
    """What the policy gives the controller at one 50 Hz step; leading axes [...] are free."""

    action: jax.Array  # [..., 12] a_t, the actor's mean (raw; the env scales and clips it)
    q_ref: jax.Array  # [..., 12] q_r + q_default, absolute joint angles [rad]
    q_r: jax.Array  # [..., 12] CENet's estimate of q_{t+1} - q_default
    v_hat: jax.Array  # [..., 3] body linear velocity estimate
    z: jax.Array  # [..., 16] latent (its mean μ_z)


@struct.dataclass
class Policy:
    """A loaded policy: parameters and normaliser statistics (pytree) + modules (static)."""

    cenet_params: Any
    actor_params: Any
    obs_mean: dict[str, jax.Array]  # {"state": [45], "history": [225]}
    obs_std: dict[str, jax.Array]
    q_default: jax.Array  # [12]
    cenet: CENet = struct.field(pytree_node=False)
    actor: Actor = struct.field(pytree_node=False)
    obs_clip: float | None = struct.field(pytree_node=False, default=None)
    oracle_velocity: bool = struct.field(pytree_node=False, default=False)


V_HAT_SCALE = 2.0  # legged_gym obs_scales.lin_vel


def normalize(
    obs: Mapping[str, jax.Array],
    mean: Mapping[str, jax.Array],
    std: Mapping[str, jax.Array],
    clip: float | None,
) -> dict[str, jax.Array]:
    """(x - mean) / std per entry, clipped to ±clip; the trainer uses the same function."""
    keys = tuple(mean)
    mean_std = running_statistics.NestedMeanStd(mean=dict(mean), std={k: std[k] for k in keys})
    return running_statistics.normalize({k: obs[k] for k in keys}, mean_std, max_abs_value=clip)


def forward(
    cenet: CENet,
    actor: Actor,
    cenet_params: Any,
    actor_params: Any,
    state: jax.Array,
    history: jax.Array,
    noise: jax.Array,
    v_true: jax.Array | None = None,
) -> tuple[tuple[jax.Array, jax.Array], CENetOutput]:
    """π(a | o_t, v̂_t, z_t) and φ_e(o_t^H) on normalised inputs; shared by training and act.

    The encoder outputs enter the actor through stop_gradient (DreamWaQ): the actor's loss
    does not train the CENet.

    Args:
      state: o_t [..., 45]; history: o_t^H [..., 225]; noise: ε [..., 16] for z = μ + σ·ε.
      v_true: the true body velocity [..., 3] (m/s) to feed the actor in v̂'s place (the
        "oracle velocity" ablation, PPOConfig.oracle_velocity; legged_gym's actor sees it);
        None: the CENet's estimate.

    Returns:
      ((loc [..., 12], scale [..., 12]), CENetOutput).
    """
    out = cenet.apply(cenet_params, history, noise)
    # v̂ (m/s) enters the actor scaled as legged_gym scales base velocity (obs_scales.lin_vel),
    # so it is O(1) like the actor's normalised inputs.
    v_hat = jax.lax.stop_gradient(out.v_hat if v_true is None else v_true) * V_HAT_SCALE
    z = jax.lax.stop_gradient(out.z)
    return actor.apply(actor_params, state, v_hat, z), out


def stack(policies: Sequence[Policy]) -> Policy:
    """P policies of the same networks as one Policy whose arrays have a leading axis [P]
    (e.g. the snapshots of one training run): `act` then runs policy p on the p-th of P equal,
    consecutive blocks of the robots. Raises ValueError for policies of other networks."""
    if not policies:
        raise ValueError("stack: no policies")
    first = policies[0]
    static = lambda p: (p.cenet, p.actor, p.obs_clip, p.oracle_velocity)  # noqa: E731
    for i, p in enumerate(policies[1:], 1):
        if static(p) != static(first) or jax.tree.structure(p) != jax.tree.structure(first) or any(
                a.shape != b.shape for a, b in zip(jax.tree.leaves(p), jax.tree.leaves(first))):
            raise ValueError(f"stack: policy {i} has other networks or settings than policy 0; "
                             "stack only snapshots of one run")
    return jax.tree.map(lambda *xs: jnp.stack(xs), *policies)


def num_stacked(policy: Policy) -> int:
    """P of a stacked Policy (`stack`), 0 for a single one."""
    return int(policy.q_default.shape[0]) if policy.q_default.ndim == 2 else 0


def act(policy: Policy, obs: Mapping[str, jax.Array]) -> PolicyOutput:
    """The deterministic policy step; obs holds at least "state" [..., 45], "history" [..., 225].

    A stacked policy (`stack`, P policies) takes obs [B, ...] with B = P n: robots p n .. (p+1) n - 1
    are run by policy p.
    """
    P = num_stacked(policy)
    if P:
        blocks = jax.tree.map(lambda x: x.reshape((P, x.shape[0] // P) + x.shape[1:]), dict(obs))
        out = jax.vmap(_act)(policy, blocks)
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), out)
    return _act(policy, obs)


def _act(policy: Policy, obs: Mapping[str, jax.Array]) -> PolicyOutput:
    nobs = normalize(obs, policy.obs_mean, policy.obs_std, policy.obs_clip)
    noise = jnp.zeros(nobs["history"].shape[:-1] + (policy.cenet.config.latent_size,))
    (loc, _), out = forward(
        policy.cenet,
        policy.actor,
        policy.cenet_params,
        policy.actor_params,
        nobs["state"],
        nobs["history"],
        noise,
        obs["velocity"] if policy.oracle_velocity else None,
    )
    return PolicyOutput(
        action=loc, q_ref=out.q_r + policy.q_default, q_r=out.q_r, v_hat=out.v_hat, z=out.z
    )


def policy_meta(
    cenet_config: CENetConfig,
    network_config: ActorCriticConfig,
    obs_size: int,
    action_size: int,
    q_default: Sequence[float] | None,
    obs_clip: float | None,
    oracle_velocity: bool = False,
) -> dict[str, Any]:
    """The JSON section (under META_KEY) that `load_policy` rebuilds the networks from."""
    return {
        "cenet": dataclasses.asdict(cenet_config),
        "networks": dataclasses.asdict(network_config),
        "obs_size": int(obs_size),
        "action_size": int(action_size),
        "q_default": None if q_default is None else [float(q) for q in q_default],
        "obs_clip": None if obs_clip is None else float(obs_clip),
        "oracle_velocity": bool(oracle_velocity),
    }


def _tuples(d: Mapping[str, Any]) -> dict[str, Any]:
    """JSON gives lists; the frozen configs hold tuples."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def load_policy(
    path: str | pathlib.Path = DEFAULT_CHECKPOINT,
    q_default: Sequence[float] | jax.Array | None = None,
) -> Policy:
    """Loads the CENet and actor of a checkpoint written by `python -m train`.

    Args:
      path: a step folder, a checkpoint root or a training output folder (the latest step).
      q_default: the default joint angles [12]; None reads them from the checkpoint's JSON.

    Raises:
      checkpoint_io.CheckpointError: missing, corrupt or incomplete checkpoint.
    """
    tree, meta = checkpoint_io.restore(path)
    step_dir = checkpoint_io.find_checkpoint(path)
    try:
        section = meta[META_KEY]
        cenet_config = CENetConfig(**_tuples(section["cenet"]))
        network_config = ActorCriticConfig(**_tuples(section["networks"]))
        params = tree["params"]
        cenet_params, actor_params = params["cenet"], params["actor"]
        mean = {k: jnp.asarray(tree["normalizer"]["mean"][k]) for k in POLICY_OBS_KEYS}
        std = {k: jnp.asarray(tree["normalizer"]["std"][k]) for k in POLICY_OBS_KEYS}
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"checkpoint {step_dir} holds no policy: missing {e}") from e
    if q_default is None:
        q_default = section.get("q_default")
        if q_default is None:
            raise CheckpointError(f"checkpoint {step_dir} records no q_default; pass q_default")
    q_default = jnp.asarray(q_default, dtype=jnp.float32)
    if q_default.shape != (cenet_config.q_size,):
        n = cenet_config.q_size
        raise ValueError(f"q_default must have shape ({n},), got {q_default.shape}")
    return Policy(
        cenet_params=jax.tree.map(jnp.asarray, cenet_params),
        actor_params=jax.tree.map(jnp.asarray, actor_params),
        obs_mean=mean,
        obs_std=std,
        q_default=q_default,
        cenet=CENet(cenet_config, obs_size=section["obs_size"]),
        actor=make_actor(network_config, section["action_size"]),
        obs_clip=section["obs_clip"],
        oracle_velocity=bool(section.get("oracle_velocity", False)),
    )

