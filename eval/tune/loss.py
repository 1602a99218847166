"""A differentiable loss of a disturbed rollout in RL2AC's settings.

The settings Section VI-VII tune by hand, kappa (Eq. 12), lambda0 and k0 (Eq. 14) and Gamma0
(Eq. 13's initial gain), are log-parametrised, theta = log(kappa, lambda0, k0, gamma0) [4], so
every step of a gradient method keeps them positive. Two bounds the controller needs are kept
by construction: lambda0 <= 1 / dt (the forgetting factor 1 - dt lambda of Eq. 13 stays >= 0) and
gamma0 <= GAMMA0_MARGIN k0 (Eq. 14 bounds |Gamma| by k0 only when |Gamma0| < k0).

The loss of one batched rollout (policy + CENet at 50 Hz, the controller and mjx.step at 1 kHz,
every robot with the same settings) is the mean over robots and policy steps of

    alive * (|v_xy - v_cmd,xy|^2 + w_tilt |g_xy|^2) + (1 - alive) * fall_cost

with v the true body velocity, g the projected gravity (its xy part grows as the trunk tilts
towards a fall) and alive 1 until the robot first falls. alive is a step function of the state:
its gradient is zero, so a fall enters the gradient only through the tilt and the velocity error
before it (the differentiable part of "falling"); fall_cost makes the loss count it.

Memory: with `remat` the policy step is a `jax.checkpoint` (its 20 substeps are recomputed in the
backward pass) and so is each substep (EnvConfig.sim.remat_substeps): the backward pass stores one
env state per policy step and one mjx.Data per substep of the step it is in, not every
intermediate of every `mjx.step`. Contact makes long-horizon gradients unreliable (a foot
touching down a millisecond earlier is a jump in the force, and over a longer horizon a jump in
the loss): `window` cuts the horizon into truncated windows (the state's gradient is stopped
between them; the settings' is not), and `es_gradient` estimates the gradient of the loss
smoothed over theta (antithetic Gaussian perturbations, forward rollouts only), which sees the
jumps that a pathwise gradient misses (studies/tune_reliability.py measures both).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from envs.a1 import model as a1_model
from envs.a1.env import A1Env, EnvConfig, SimConfig, VmapEnv
from eval import programs
from rl2ac_jax import controller as ctrl_lib
from rl2ac_jax import policy as policy_lib

TUNED = ("kappa", "lambda0", "k0", "gamma0")  # theta's order
GAMMA0_MARGIN = 0.99  # gamma0 <= 0.99 k0: above the grid's fast start (0.98 k0), so Adam starts on it unclipped


def encode(settings: dict) -> jax.Array:
    """theta [4] = log of (kappa, lambda0, k0, gamma0); a missing one is the Params default."""
    values = [float(settings.get(k, getattr(ctrl_lib.Params, k))) for k in TUNED]
    bad = [k for k, v in zip(TUNED, values) if not v > 0]
    if bad:
        raise ValueError(f"tune: {bad[0]}={settings.get(bad[0])!r} must be > 0 to be log-parametrised "
                         "(kappa = 0 turns the composite term off; tune from a small positive value)")
    return jnp.log(jnp.asarray(values, jnp.float32))


def decode(theta: jax.Array, dt: float, variant: str = "diagonal", num_joints: int = 12) -> dict:
    """The settings of theta [4] (jnp scalars), with lambda0 <= 1 / dt and |Gamma0| <= margin k0
    (gamma0 <= margin k0 per joint for "diagonal"; |gamma0 I|_F = sqrt(n) gamma0 for "full")."""
    kappa, lambda0, k0, gamma0 = (jnp.exp(theta[i]) for i in range(4))
    norm_of_one = 1.0 if variant == "diagonal" else float(np.sqrt(num_joints))
    return {"kappa": kappa, "lambda0": jnp.minimum(lambda0, 1.0 / dt), "k0": k0,
            "gamma0": jnp.minimum(gamma0, GAMMA0_MARGIN * k0 / norm_of_one)}


def settings_of(theta, dt: float, variant: str = "diagonal") -> dict:
    """decode as plain floats (for reports and sweeps.Condition.settings)."""
    return {k: float(v) for k, v in decode(jnp.asarray(theta), dt, variant).items()}


def with_theta(base: ctrl_lib.Params, theta: jax.Array) -> ctrl_lib.Params:
    return base.replace(**decode(theta, float(base.dt), base.variant))


@dataclasses.dataclass(frozen=True)
class LossConfig:
    w_tilt: float = 1.0  # weight of |g_xy|^2 (1 - cos of the tilt, squared-ish; a fall's precursor)
    fall_cost: float = 1.0  # per policy step after a fall ((m/s)^2: twice a 0.7 m/s error)
    window: int = 0  # policy steps per truncated window (0: the whole horizon)
    remat: bool = True  # jax.checkpoint over the policy steps (and the env's substeps)

    def __post_init__(self):
        for f in ("w_tilt", "fall_cost"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"LossConfig.{f}={getattr(self, f)!r}: must be >= 0")
        if int(self.window) < 0:
            raise ValueError(f"LossConfig.window={self.window!r}: must be >= 0 (0: no truncation)")


# MJX's Newton solve is a lax.while_loop (reverse-mode autodiff fails) unless it runs exactly one
# iteration, which it then unrolls. Gradients are therefore taken through the one-iteration
# contact solve. The grid and ES score the same loss in the same env, so the three ways of tuning
# minimise one objective; all three are then checked on held-out robots in the sweeps' default
# env (3 iterations).
GRADIENT_SOLVER_ITERATIONS = 1


def tuning_env(remat: bool = True, variant: str = "diagonal") -> A1Env:
    """The sweeps' env (RL2AC, no auto-reset, no time limit) with checkpointed substeps and the
    one-iteration contact solve that reverse mode can go through (built once per process)."""
    return programs.env(EnvConfig(law="rl2ac", variant=variant, auto_reset=False, episode_length=10**9,
                                  sim=SimConfig(remat_substeps=remat, solver_iterations=GRADIENT_SOLVER_ITERATIONS)))


def memo(kind: str, key: tuple, build):
    """build() once per process for (kind, key) (eval/programs.py's cache): the same loss function
    object for the same env object (tuning_env builds one per config; an env is keyed by identity,
    since its ctrl_params are part of the loss), axes, horizon and config, so jax.jit's cache of its
    traced programs serves every tuning run of the process."""
    return programs.memo(("tune", kind) + key, build)


def make_loss(env: A1Env, in_axes, num_steps: int, cfg: LossConfig = LossConfig()):
    """(theta, policy, model, keys, dists, command, adapt, window=None) -> (loss, aux),
    differentiable in theta; one function object per (env, in_axes, num_steps, cfg).

    See make_params_loss; theta [4] sets kappa, lambda0, k0, gamma0 of env.ctrl_params."""
    return memo("loss", (env, programs.axes_key(in_axes), num_steps, cfg),
                lambda: _make_loss(env, in_axes, num_steps, cfg))


def _make_loss(env, in_axes, num_steps, cfg):
    loss_of_params = make_params_loss(env, in_axes, num_steps, cfg)

    def loss(theta, *args, window=None):
        return loss_of_params(with_theta(env.ctrl_params, theta), *args, window=window)

    return loss


def make_params_loss(env: A1Env, in_axes, num_steps: int, cfg: LossConfig = LossConfig()):
    """(params, policy, model, keys, dists, command, adapt, window=None) -> (loss, aux): every
    robot runs the controller Params `params` (shared; a grid point, or with_theta's); one function
    object per (env, in_axes, num_steps, cfg).

    model/in_axes: disturbance.batch_model of the robots' disturbances; keys [B, 2]; dists the
    stacked disturbances [B]; command [B, 3]; adapt [B] (0: PD only, the gradient is zero there).
    window: policy steps per truncated window, cfg.window unless given; given as an array (a
    traced int, 0: no truncation), one compiled program serves every window.
    aux: mean_vx [B] (time mean), fell [B] (0/1), costs [T] (mean over robots per step),
    robot_loss [B] (each robot's mean cost over time; loss is their mean).
    """
    if num_steps < 1:
        raise ValueError(f"make_loss: num_steps={num_steps} must be >= 1")
    if cfg.window and num_steps % int(cfg.window):
        raise ValueError(f"make_loss: num_steps={num_steps} is not a multiple of window={cfg.window}")
    return memo("params_loss", (env, programs.axes_key(in_axes), num_steps, cfg),
                lambda: _make_params_loss(env, in_axes, num_steps, cfg))


def _make_params_loss(env, in_axes, num_steps, cfg):

    def loss(params: ctrl_lib.Params, policy: policy_lib.Policy, model, keys, dists, command, adapt, window=None):
        truncate = window is not None or bool(cfg.window)  # else no cut, and no select in the program
        window = jnp.asarray(cfg.window if window is None else window, jnp.int32)
        venv = VmapEnv(env, model, in_axes)
        state = venv.reset(keys, dists, params, None, command, adapt)

        def policy_step(carry, _):
            state, alive = carry
            # A fallen robot costs fall_cost whatever theta is; it is simulated on (no reset) and
            # its state may go non-finite, so its gradient is cut here: `where` selects the
            # cotangent, and no 0 * NaN of its dynamics' VJP reaches the shared settings.
            state = jax.tree_util.tree_map(
                lambda x: jnp.where(alive.reshape((-1,) + (1,) * (x.ndim - 1)) > 0, x, jax.lax.stop_gradient(x)),
                state)
            out = policy_lib.act(policy, state.obs)
            state = venv.step(state, jnp.concatenate([out.action, out.q_r], axis=-1))
            v_xy = state.obs["velocity"][:, :2]  # [B, 2] true body velocity
            g_xy = jax.vmap(a1_model.projected_gravity)(state.pipeline_state.qpos[:, 3:7])[:, :2]
            alive = alive * (1.0 - jax.lax.stop_gradient(state.metrics["fall"]))
            tracking = jnp.sum((v_xy - command[:, :2]) ** 2, -1) + cfg.w_tilt * jnp.sum(g_xy ** 2, -1)
            cost = jnp.where(alive > 0, tracking, cfg.fall_cost)  # [B]
            return (state, alive), (cost, v_xy[:, 0] * alive, alive)

        body = jax.checkpoint(policy_step) if cfg.remat else policy_step

        def truncated_step(carry, i):
            state, alive = carry
            if truncate:  # a window starts at step i: the state's gradient stops there, the settings' not
                # (same values either way, so the select only routes the cotangent)
                cut = (window > 0) & (i > 0) & (i % jnp.maximum(window, 1) == 0)
                state = jax.tree_util.tree_map(lambda a, b: jnp.where(cut, a, b), _stop_state_gradient(state, params),
                                               state)
            return body((state, alive), None)

        carry = (state, jnp.ones(keys.shape[0]))
        (_, alive), ys = jax.lax.scan(truncated_step, carry, jnp.arange(num_steps))
        costs, vx, alive_t = ys  # [T, B]
        aux = {"mean_vx": vx.sum(0) / jnp.maximum(alive_t.sum(0), 1.0), "fell": 1.0 - alive,
               "costs": costs.mean(1), "robot_loss": costs.mean(0)}
        return costs.mean(), aux

    return loss


def _stop_state_gradient(state, params: ctrl_lib.Params):
    """The state with its gradient stopped, except the settings it carries (info['ctrl_params'])."""
    state = jax.lax.stop_gradient(state)
    carried = state.info["ctrl_params"]
    live = jax.tree_util.tree_map(lambda p, x: jnp.broadcast_to(p, x.shape), params, carried)
    return state.replace(info={**state.info, "ctrl_params": live})


def finite_difference(loss_fn, theta, i: int, h: float, *args) -> float:
    """Central difference of loss_fn(theta, *args)[0] in theta[i] (for checks)."""
    e = np.zeros(np.shape(theta), np.float32)
    e[i] = h
    up, down = loss_fn(theta + e, *args)[0], loss_fn(theta - e, *args)[0]
    return float((up - down) / (2 * h))


def es_gradient(loss_fn, theta, key, sigma: float, pairs: int, *args, batched=None):
    """Antithetic Gaussian-smoothing estimate of d/dtheta E[loss(theta + sigma eps)] ([4]).

    sum_i (L(theta + sigma eps_i) - L(theta - sigma eps_i)) eps_i / (2 sigma pairs), eps_i ~ N(0, I):
    the gradient of the loss smoothed at scale sigma (in log-settings), from 2 pairs forward
    rollouts; unbiased for that smoothed loss, whatever jumps contact puts into the loss itself.
    loss_fn: a jitted (theta, *args) -> (loss, aux), run 2 pairs times one after the other; or
    batched (es_batched(loss_fn), jitted once by the caller): the 2 pairs rollouts as one vmapped
    program, the same numbers (on a GPU 2 pairs x 256 robots use the card better than 256 at a
    time; not timed there yet).
    Returns (estimate, mean loss of the pairs)."""
    eps, thetas = es_perturbations(theta, key, sigma, pairs)
    if batched is not None:
        losses = batched(thetas, *args)[0]
        return es_estimate(losses, eps, sigma), float(jnp.mean(losses))
    grad, total = jnp.zeros(np.shape(theta)), 0.0
    for e in eps:
        up, down = loss_fn(theta + sigma * e, *args)[0], loss_fn(theta - sigma * e, *args)[0]
        grad = grad + (up - down) * e / (2.0 * sigma * pairs)
        total += float(up + down)
    return grad, total / (2 * pairs)


def es_perturbations(theta, key, sigma: float, pairs: int):
    """(eps [P, 4] ~ N(0, I), thetas [2P, 4]: theta + sigma eps, then theta - sigma eps)."""
    if not sigma > 0 or pairs < 1:
        raise ValueError(f"es_gradient: sigma={sigma} must be > 0 and pairs={pairs} >= 1")
    eps = jax.random.normal(key, (pairs,) + np.shape(theta))
    return eps, jnp.concatenate([theta + sigma * eps, theta - sigma * eps])


def es_estimate(losses, eps, sigma: float):
    """The antithetic estimate [4] from the losses [2P] at es_perturbations' thetas."""
    pairs = eps.shape[0]
    up, down = losses[:pairs], losses[pairs:]
    return jnp.sum((up - down)[:, None] * eps, axis=0) / (2.0 * sigma * pairs)


def es_batched(loss_fn):
    """loss_fn (theta [4], *args) -> (loss, aux) vmapped over thetas [P, 4], the args shared: for
    es_gradient(batched=jax.jit(es_batched(loss_fn)))."""
    return lambda thetas, *args: jax.vmap(lambda th: loss_fn(th, *args))(thetas)
