"""Deterministic evaluation during training (brax's acting.Evaluator, one episode per env)."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import sys
from typing import Any, Optional

import jax
import jax.numpy as jnp
from brax.training import acting

from eval import walk as walk_lib
from rl2ac_jax import policy as rl2ac_policy
from train import loop
from train.loop import Trainer
from train.state import TrainingState


def make_eval_policy(trainer: Trainer):
    """(params, normalizer) -> brax Policy taking the actor's mean with z = μ_z, in float32 as
    the shipped policy runs (also when training computes the networks in bfloat16)."""
    networks, clip = trainer.networks, trainer.config.ppo.obs_clip
    networks = networks._replace(cenet=networks.cenet.clone(dtype=None), actor=networks.actor.clone(dtype=None))
    oracle = trainer.config.ppo.oracle_velocity

    def eval_policy_fn(policy_params):
        params, normalizer = policy_params

        def policy(obs, key):
            del key
            nobs = rl2ac_policy.normalize(obs, normalizer.mean, normalizer.std, clip)
            noise = jnp.zeros(
                nobs["history"].shape[:-1] + (networks.cenet.config.latent_size,)
            )
            (loc, _), _ = rl2ac_policy.forward(
                networks.cenet, networks.actor, params.cenet, params.actor,
                nobs["state"], nobs["history"], noise,
                obs["velocity"] if oracle else None,
            )
            return loc, {}

        return policy

    return eval_policy_fn


def make_evaluator(trainer: Trainer, key: jax.Array) -> acting.Evaluator:
    """An Evaluator over config.num_eval_envs envs of config.episode_length steps."""
    config = dataclasses.replace(trainer.config, num_envs=trainer.config.num_eval_envs)
    eval_env = trainer.wrap_fn(trainer.base_env, config, loop.wrap_key(config))
    return acting.Evaluator(
        eval_env,
        make_eval_policy(trainer),
        num_eval_envs=config.num_eval_envs,
        episode_length=config.episode_length,
        action_repeat=1,
        key=key,
    )


def evaluate(evaluator: acting.Evaluator, state: TrainingState) -> dict[str, float]:
    """eval/episode_reward, eval/episode_reward/<name>, eval/avg_episode_length, ..."""
    metrics = evaluator.run_evaluation((state.params, state.normalizer), training_metrics={})
    return {k: float(v) for k, v in metrics.items()}


# ---- the walking check: fixed commands, nominal robots --------------------------------------

# (name, command (vx, vy, yaw rate)) evaluated during training: does it walk, turn, stand?
# eval.walk's nominal conditions, whose criteria (eval.walk.CRITERIA) train.ship checks.
WALK_COMMANDS = walk_lib.WALK_COMMANDS


@dataclasses.dataclass(frozen=True)
class WalkEvaluator:
    """Deterministic rollouts of nominal robots at fixed commands (jitted once)."""

    run: callable  # (params, normalizer, key) -> {metric: []}
    num_envs: int
    steps: int
    compiled: Optional[concurrent.futures.Future] = None  # `precompile`'s background compile


def make_walk_evaluator(trainer: Trainer, seconds: float = 5.0, settle_s: float = 1.0):
    """A WalkEvaluator for envs like rl2ac_a1 (`reset_with`, auto_reset / randomize_actuator
    config), else None. Per command: num_eval_envs nominal robots (no Table II, no auto-reset),
    the actor's mean with z = μ_z, `seconds` of walking; vx / vy / yaw rate are averaged over
    the time after `settle_s` while the robot is up, fall = fraction that fell at any time."""
    base = trainer.base_env.unwrapped
    if not (hasattr(base, "reset_with") and hasattr(base, "config")
            and hasattr(base.config, "auto_reset")):
        return None
    env = type(base)(dataclasses.replace(base.config, auto_reset=False, randomize_actuator=False,
                                         episode_length=10**9))
    policy_fn = make_eval_policy(trainer)
    n, steps = trainer.config.num_eval_envs, int(round(seconds / env.dt))
    settle = int(round(settle_s / env.dt))
    names = [name for name, _ in WALK_COMMANDS]
    commands = jnp.asarray([cmd for _, cmd in WALK_COMMANDS], jnp.float32)  # [C, 3]
    batch = len(names) * n
    cmd = jnp.repeat(commands, n, axis=0)  # [C n, 3]
    reset = jax.vmap(lambda k, c: env.reset_with(k, command=c))
    step = jax.vmap(env.step)

    def run(params, normalizer, key):
        policy = policy_fn((params, normalizer))
        state = reset(jax.random.split(key, batch), cmd)

        def body(carry, t):
            state, alive = carry
            action, _ = policy(state.obs, None)
            state = step(state, action)
            alive = alive * (1.0 - state.metrics["fall"])
            v = state.obs["velocity"]  # [B, 3] true body-frame base velocity
            w_z = state.pipeline_state.qvel[:, 5]  # free joint: body-frame angular velocity
            use = alive * (t >= settle)
            return (state, alive), (v[:, 0] * use, v[:, 1] * use, w_z * use, use)

        (_, alive), (vx, vy, wz, use) = jax.lax.scan(body, (state, jnp.ones(batch)), jnp.arange(steps))
        count = jnp.maximum(jnp.sum(use, 0), 1.0)  # [C n]
        per = lambda x: (jnp.sum(x, 0) / count).reshape(len(names), n).mean(-1)  # noqa: E731
        vx, vy, wz = per(vx), per(vy), per(wz)
        fall = (1.0 - alive).reshape(len(names), n).mean(-1)
        out = {}
        for i, name in enumerate(names):
            out[f"walk/{name}/vx"], out[f"walk/{name}/vy"] = vx[i], vy[i]
            out[f"walk/{name}/yaw_rate"], out[f"walk/{name}/fall"] = wz[i], fall[i]
        return out

    return WalkEvaluator(jax.jit(run), n, steps)


def _spec(x: Any) -> Any:
    """The abstract value of a parameter or normaliser leaf as the check will be called with it:
    its own sharding where it is committed (the training loop's, sharding.place: to the one device,
    or replicated on several), none where it is not (a jitted call keys its cache on that too)."""
    if not hasattr(x, "shape"):
        return x
    return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding if getattr(x, "committed", False) else None)


def precompile(evaluator: WalkEvaluator, state: TrainingState) -> WalkEvaluator:
    """The evaluator with its program traced here and compiled in a background thread.

    `python -m train` calls it after the first iteration, so the walk check compiles while
    training runs (not while the iteration compiles: both would autotune on the GPU at once); a
    check that falls due before the compile is done is skipped (`ready`), so training does not
    stop for it (the compile: 23 s on one H100 at the default 128 robots per command, without a
    compilation cache; on one H200 at 16384 envs, with training beside it, the checks at
    iterations 10-50 were skipped).
    The jitted `run` finds the executable in its cache: the abstract arguments carry the shardings
    of the arrays it is given (the loop's: committed to the one device, or replicated on several; the key
    uncommitted). If the background compile fails, `walk` says so once and compiles at the check.
    """
    key = jax.random.PRNGKey(0)  # as the loop's keys: uncommitted, so no sharding in its spec
    args = (*jax.tree.map(_spec, (state.params, state.normalizer)), jax.ShapeDtypeStruct(key.shape, key.dtype))
    lowered = evaluator.run.lower(*args)  # tracing holds the GIL: here; XLA's compile does not
    return dataclasses.replace(evaluator, compiled=loop.compile_in_background(lowered, "walk-compile"))


def ready(evaluator: WalkEvaluator) -> bool:
    """Whether a check now runs without waiting for its background compile (none pending)."""
    return evaluator.compiled is None or evaluator.compiled.done()


_warned: list = []  # the failed background compile is reported once per process


def walk(evaluator: WalkEvaluator, state: TrainingState, key: jax.Array) -> dict[str, float]:
    """walk/<command>/{vx, vy, yaw_rate, fall} of the current policy."""
    if evaluator.compiled is not None:  # waits for the background compile rather than start a second
        error = evaluator.compiled.exception()
        if error is not None and not _warned:  # the jitted call below compiles and raises what is wrong
            _warned.append(True)
            print(f"warning: the walking check's background compile failed ({type(error).__name__}: "
                  f"{error}); compiling it at the check", file=sys.stderr)
    out = evaluator.run(state.params, state.normalizer, key)
    return {k: float(v) for k, v in jax.device_get(out).items()}
