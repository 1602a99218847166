"""The training loop: collect → update, jitted as one iteration, repeated.

`run` is a generator: it yields a `Progress` after every iteration and leaves logging,
checkpoints and progress bars to its caller (`python -m train`, benchmarks/train.py, tests).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import sys
import threading
import time
from typing import Any, Callable, Iterator, Optional

import jax
import numpy as np
import optax
from brax import envs

from rl2ac_jax import sharding
from train import environment, rollout, update
from train.config import ConfigError, TrainConfig
from train.state import (
    Networks,
    TrainingState,
    check_observation_size,
    init_training_state,
    make_networks,
    make_optimizer,
)


@dataclasses.dataclass(frozen=True)
class Trainer:
    """The pieces of a run that do not change between iterations."""

    config: TrainConfig
    env: envs.Env  # batched, auto-resetting
    base_env: envs.Env  # the unbatched env
    wrap_fn: environment.WrapFn
    networks: Networks
    optimizer: optax.GradientTransformation
    sizes: dict[str, int]  # observation entry -> size
    action_size: int
    iteration: "Bound"  # jitted (TrainingState, env State) -> (.., .., metrics)
    reset: "Bound"  # jitted [num_envs, 2] keys (, tile=[num_envs, 2]) -> env State
    init: Callable[[jax.Array], TrainingState]  # jitted PRNG key -> fresh TrainingState
    compiled: Optional[concurrent.futures.Future] = None  # `precompile`'s background compile of `iteration`
    warmup: Optional["Trainer"] = None  # config.warmup_envs: the smaller batch's trainer, run first
    # After a warmup's compile the num_envs iteration's waits for this too (`precompile`'s gate);
    # `run` sets it at the switch to num_envs, so it never waits past that.
    gate: Optional[threading.Event] = None


@dataclasses.dataclass(frozen=True)
class Start:
    """Where a run begins: a fresh state or one restored from a checkpoint."""

    state: TrainingState
    iteration: int = 0
    env_steps: int = 0
    env_tiles: Optional[np.ndarray] = None  # [num_envs, 2] curriculum tiles (train/curriculum_state.py)


@dataclasses.dataclass(frozen=True)
class Progress:
    """Yielded after each iteration; `state` is donated to the next one (copy it to keep it)."""

    iteration: int  # iterations completed
    env_steps: int
    state: TrainingState
    metrics: dict[str, float]
    seconds: float  # wall time of this iteration (the first one includes compilation)
    env_state: Any = None  # the batched env state after it (donated too)


def make_iteration(
    env: envs.Env, networks: Networks, optimizer: optax.GradientTransformation,
    config: TrainConfig,
) -> Callable[[TrainingState, envs.State], tuple[TrainingState, envs.State, dict]]:
    """collect (unroll_length steps of every env) then update; pure, to be jitted."""
    ppo = config.ppo

    def iteration(state: TrainingState, env_state: envs.State):
        key, k_collect = jax.random.split(state.key)
        policy = rollout.make_behaviour_policy(networks, state.params, state.normalizer, ppo)
        env_state, data = rollout.collect(env, env_state, policy, k_collect, ppo.unroll_length)
        state, metrics = update.update(state.replace(key=key), data, networks, optimizer, ppo)
        return state, env_state, {**metrics, **rollout.rollout_metrics(data)}

    return iteration


def make_trainer(
    config: TrainConfig,
    env: Optional[envs.Env] = None,
    wrap_fn: Optional[environment.WrapFn] = None,
) -> Trainer:
    """Builds env, networks, optimiser and the jitted iteration (compiled on first call).

    Args:
      config: the run.
      env: an unbatched brax Env (tests pass a fake one); None builds `config.env_name`.
      wrap_fn: batches and auto-resets the env; None: `environment.choose_wrap`.
    """
    devices = jax.local_device_count()
    if config.num_envs % devices:
        raise ConfigError(
            f"num_envs ({config.num_envs}) must be divisible by the {devices} devices"
        )
    env = environment.make_env(config) if env is None else env
    sizes = check_observation_size(config, env.observation_size)
    action_size = int(env.action_size)
    wrap_fn = wrap_fn or environment.choose_wrap(env, config)
    wrapped = wrap_fn(env, config, wrap_key(config))
    networks = make_networks(config, sizes, action_size)
    optimizer = make_optimizer(config.ppo)
    # The per-slot model fields (Table II) go into the programs as arguments, not constants: the
    # programs, and so their compilation-cache entries, are then the same for every seed.
    fields = _placed_fields(environment.slot_fields(wrapped), config.num_envs)

    def iteration(fields, state, env_state):
        env = environment.bind_slot_fields(wrapped, fields)
        return make_iteration(env, networks, optimizer, config)(state, env_state)

    def reset(fields, keys, **kwargs):
        return environment.bind_slot_fields(wrapped, fields).reset(keys, **kwargs)

    init = functools.partial(init_training_state, networks, optimizer, sizes)
    warmup_config = config.warmup_config()  # the same env, networks and state; other batch shapes
    warmup = None if warmup_config is None else make_trainer(warmup_config, env, wrap_fn)
    return Trainer(
        config=config,
        env=wrapped,
        base_env=env,
        wrap_fn=wrap_fn,
        networks=networks,
        optimizer=optimizer,
        sizes=sizes,
        action_size=action_size,
        iteration=Bound(jax.jit(iteration, donate_argnums=(1, 2)), fields),
        reset=Bound(jax.jit(reset), fields),
        init=jax.jit(init),
        warmup=warmup,
    )


@dataclasses.dataclass(frozen=True, eq=False)
class Bound:
    """A jitted program whose first argument, the env's per-slot model fields, is bound here:
    called and lowered with the remaining arguments."""

    jitted: Any
    fields: dict  # {name: [num_envs, ...]}, placed as the loop's batched arrays are

    def __call__(self, *args, **kwargs):
        return self.jitted(self.fields, *args, **kwargs)

    def lower(self, *args, **kwargs):
        return self.jitted.lower(self.fields, *args, **kwargs)


def _placed_fields(fields: dict, num_envs: int) -> dict:
    """Per-slot fields where the env state's batched leaves are: committed to the one device,
    or split over several along the batch (sharding.shard_batch)."""
    return sharding.place(fields) if jax.device_count() == 1 else sharding.shard_batch(fields, num_envs)


def wrap_key(config: TrainConfig) -> jax.Array:
    """Seeds the wrapper's per-slot randomization; the same on resume."""
    return jax.random.fold_in(jax.random.PRNGKey(config.seed), 1)


def fresh_start(trainer: Trainer) -> Start:
    """Initial parameters from config.seed."""
    return Start(state=trainer.init(jax.random.PRNGKey(trainer.config.seed)))


def abstract_state(trainer: Trainer) -> TrainingState:
    """Shapes, dtypes and shardings of a TrainingState (a restore target; nothing computed)."""
    sharding = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    shapes = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding), shapes)


def abstract_env_state(trainer: Trainer) -> Any:
    """Shapes, dtypes and shardings of the batched env state that `run` hands the iteration (its
    reset from keys split off a placed state: committed to the device, or split over the devices
    by sharding.shard_batch); nothing computed."""
    n = trainer.config.num_envs
    shapes = jax.eval_shape(trainer.reset, jax.ShapeDtypeStruct((n, 2), jax.numpy.uint32))
    return _placed(shapes, batch=n)


def _placed(shapes: Any, batch: Optional[int] = None) -> Any:
    """ShapeDtypeStructs with the shardings the loop's arrays have (committed to the one device;
    on several, leaves with the leading axis `batch` split, the rest replicated) and their weak
    types (a jitted call keys its cache on both: the A1 env's per-robot gains are weak floats)."""
    if jax.device_count() == 1:
        one = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        where = lambda x: one  # noqa: E731
    else:
        split = jax.sharding.NamedSharding(sharding.mesh(), jax.sharding.PartitionSpec("batch"))
        where = lambda x: split if batch is not None and x.ndim and x.shape[0] == batch else sharding.replicated()  # noqa: E731
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=where(x), weak_type=x.weak_type),
                        shapes)


def precompile(trainer: Trainer, env_steps: int = 0, gate: Optional[threading.Event] = None) -> Trainer:
    """The trainer with its iteration traced here and compiled in a background thread.

    `python -m train` calls it before the state is initialised or restored, so XLA compiles the
    iteration while the init and the envs' reset compile and run (XLA's compile does not hold
    the GIL). `run` waits for it before the first iteration, whose jitted call then finds the
    executable in its cache: the abstract arguments carry the shardings `run` gives the state
    (sharding.place) and the env state. If the background compile fails, `run` says so and the
    first call compiles as without it.

    With a warmup (config.warmup_envs) that a run starting at `env_steps` still has ahead, the
    warmup's iteration is the one traced here; the num_envs reset and iteration are traced and
    compiled in a background thread once the warmup's has compiled and `gate` (if given) is set, while the
    warmup trains: `python -m train` sets it once the walk check's program, needed sooner, has
    compiled (two compiles at once autotune on the GPU at once and both take longer).
    """
    if trainer.warmup is not None and env_steps < trainer.warmup.config.num_timesteps:
        warmup = precompile(trainer.warmup)
        return dataclasses.replace(trainer, warmup=warmup, gate=gate,
                                   compiled=_after(warmup.compiled, lambda: _compile_after_warmup(trainer), gate))
    return dataclasses.replace(trainer, compiled=compile_in_background(_lower(trainer), "iteration-compile"))


def _placed_state(trainer: Trainer) -> Any:
    """The TrainingState's shapes as sharding.place puts the state (nothing computed)."""
    return _placed(jax.eval_shape(trainer.init, jax.random.PRNGKey(0)))


def _lower(trainer: Trainer) -> Any:
    """The iteration lowered for the arguments `run` gives it (tracing holds the GIL)."""
    return trainer.iteration.lower(_placed_state(trainer), abstract_env_state(trainer))


def _lower_reset(trainer: Trainer) -> Any:
    """The envs' reset lowered for the keys `run` gives it: [num_envs, 2], split from the placed
    state's key (committed to the one device, or replicated on several)."""
    key = _placed_state(trainer).key
    return trainer.reset.lower(jax.ShapeDtypeStruct((trainer.config.num_envs, *key.shape), key.dtype,
                                                    sharding=key.sharding))


def _compile_after_warmup(trainer: Trainer) -> Any:
    """The num_envs phase's programs: the envs' reset at num_envs (else compiled at the switch),
    then the iteration, whose executable is the Future's result."""
    try:
        _lower_reset(trainer).compile()
    except Exception:  # noqa: BLE001  (the reset then compiles at the switch; the iteration still here)
        pass
    return _lower(trainer).compile()


def _after(first: concurrent.futures.Future, job: Callable[[], Any],
           gate: Optional[threading.Event] = None) -> concurrent.futures.Future:
    """`job` in a thread of its own once `first` is done (whether or not it failed) and `gate`,
    if given, is set. The wait is a daemon thread, so a run that ends before the gate opens (a
    time limit inside the warmup, an error, Ctrl-C) exits without it; the job then starts in an
    ordinary one (the exit waits for a compile in flight, and none starts once the exit began)."""
    future: concurrent.futures.Future = concurrent.futures.Future()

    def then():
        concurrent.futures.wait([first])
        if gate is not None:
            gate.wait()
        try:
            started = in_background(job, "iteration-compile-after-warmup")
        except RuntimeError as error:  # the interpreter is exiting: no new compile
            future.set_exception(error)
            return
        started.add_done_callback(lambda done: _copy(done, future))

    threading.Thread(target=then, name="iteration-compile-gate", daemon=True).start()
    return future


def _copy(done: concurrent.futures.Future, to: concurrent.futures.Future) -> None:
    error = done.exception()
    if error is None:
        to.set_result(done.result())
    else:
        to.set_exception(error)


def compile_in_background(lowered: Any, name: str) -> concurrent.futures.Future:
    """XLA's compile of a lowered program in a thread of its own (it does not hold the GIL)."""
    return in_background(lowered.compile, name)


def in_background(job: Callable[[], Any], name: str) -> concurrent.futures.Future:
    """`job()` in a thread of its own; its Future (the interpreter's exit waits for the thread:
    a compile in flight finishes)."""
    pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix=name)
    future = pool.submit(job)
    pool.shutdown(wait=False)
    return future


def _wait_for(compiled: Optional[concurrent.futures.Future]) -> None:
    """Blocks until the background compile is done (rather than start a second one)."""
    if compiled is not None and compiled.exception() is not None:
        error = compiled.exception()
        print(f"warning: the iteration's background compile failed ({type(error).__name__}: {error}); "
              "compiling it at the first iteration", file=sys.stderr)


def run(trainer: Trainer, start: Start) -> Iterator[Progress]:
    """Iterates from `start` until config.num_timesteps env steps; yields after each iteration.

    The envs are reset at the start (also when resuming: env states are not checkpointed, only
    the curriculum's tiles, which `start.env_tiles` puts each robot back on). With a warmup, its
    trainer iterates first, up to its own num_timesteps (config.warmup_steps), then the envs are
    reset at num_envs and this trainer carries on from the warmup's state; a resumed run past
    the warmup starts at num_envs.
    """
    state = sharding.place(start.state)  # fresh or restored: the same arguments, the same programs
    iteration, env_steps, tiles = start.iteration, start.env_steps, start.env_tiles
    phases = [t for t in (trainer.warmup, trainer) if t is not None and env_steps < t.config.num_timesteps]
    for phase in phases:
        config = phase.config
        key, k_reset = jax.random.split(state.key)
        state = state.replace(key=key)
        keys = jax.random.split(k_reset, config.num_envs)
        if tiles is None:
            env_state = phase.reset(keys)
        else:
            env_state = phase.reset(keys, tile=np.asarray(tiles, np.int32))
        tiles = None  # a warmup excludes the terrain curriculum (TrainConfig)
        # Several devices: the env batch is split over all of them, parameters replicated; the jitted
        # iteration then runs SPMD and XLA averages the gradients across devices.
        env_state = sharding.shard_batch(env_state, config.num_envs)
        if phase.gate is not None:  # num_envs after a warmup: its compile may start now at the latest
            phase.gate.set()
        _wait_for(phase.compiled)
        while env_steps < config.num_timesteps:
            tic = time.perf_counter()
            state, env_state, metrics = phase.iteration(state, env_state)
            metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
            iteration += 1
            env_steps += config.steps_per_iteration
            yield Progress(iteration, env_steps, state, metrics, time.perf_counter() - tic, env_state)


def host_copy(tree: Any) -> Any:
    """A host (numpy) copy of a pytree, safe from buffer donation."""
    return jax.tree.map(np.asarray, jax.device_get(tree))
