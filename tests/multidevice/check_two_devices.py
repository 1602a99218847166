"""Run under XLA_FLAGS=--xla_force_host_platform_device_count=2 (tests/test_multidevice.py).

Prints one JSON line: whether the sharded runs match the unsharded ones and use both devices.
"""

import json
import os
import sys

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # tests/

out = {"devices": jax.device_count()}

# ---- a sweep: 4 robots (2 groups x 2), sharded vs one device ----
from envs.a1 import disturbance as D  # noqa: E402
from eval import policies, sweeps  # noqa: E402
from rl2ac_jax import sharding  # noqa: E402

policy = jax.jit(policies.untrained_policy)(jax.random.PRNGKey(0))  # as the suite's sweep_policy
conds = [sweeps.Condition("load", D.payload(5.0))]
seen = []
real_shard = sharding.shard_batch


def spy(tree, batch):  # records where the sweep's robot state really lives
    out_tree = real_shard(tree, batch)
    seen.append(len(out_tree[1].pipeline_state.qpos.sharding.device_set))
    return out_tree


sharding.shard_batch = spy
g1 = sweeps.run(conds, policy, num_robots=2, seconds=0.1, warmup=0.02, shard=True, progress=False)
sharding.shard_batch = real_shard
# the one-device run is the test's own (tests/test_multidevice.py): the suite's compiled program
out["sweep_mean_vx"] = {g.mode: np.asarray(g.per_robot["mean_vx"]).tolist() for g in g1}
out["sweep_sharded_devices"] = min(seen) if seen else 0

# ---- training: one iteration of the fake env, sharded vs one device ----
from fake_env import FakeA1Env  # noqa: E402
from train import loop  # noqa: E402
from train.config import PPOConfig, TrainConfig  # noqa: E402

config = TrainConfig(num_envs=4, num_timesteps=16, episode_length=8,
                     ppo=PPOConfig(unroll_length=4, num_minibatches=2, num_epochs=1))
trainer = loop.make_trainer(config, env=FakeA1Env(episode_length=8))
start = loop.fresh_start(trainer)
sharded = next(loop.run(trainer, start)).state
params_sharded = loop.host_copy(sharded.params)
out["train_params_devices"] = len(jax.tree.leaves(sharded.params)[0].sharding.device_set)

# ---- the walking check compiled in the background (train/evaluate.py precompile) on 2 devices ----
import jax.numpy as jnp  # noqa: E402

from train import evaluate  # noqa: E402

compiles = []
jax.monitoring.register_event_duration_secs_listener(
    lambda name, secs, **kw: compiles.append(name) if name == "/jax/core/compile/backend_compile_duration" else None)
names = [name for name, _ in evaluate.WALK_COMMANDS]


def stand_in(params, normalizer, key):  # the fake env has no fixed commands: a check of the same signature
    s = sum(jnp.sum(x) for x in jax.tree.leaves(params)) * 0.0 + jax.random.uniform(key)
    return {f"walk/{n}/{m}": s for n in names for m in ("vx", "vy", "yaw_rate", "fall")}


walker = evaluate.precompile(evaluate.WalkEvaluator(jax.jit(stand_in), 1, 1), sharded)
walker.compiled.result()
before = len(compiles)
evaluate.walk(walker, sharded, jax.random.PRNGKey(2))  # the key as train/__main__.py makes it
out["walk_check_compiles"] = len(compiles) - before

# ---- the iteration compiled in the background (train/loop.py precompile) on 2 devices ----
pre = loop.precompile(loop.make_trainer(config, env=FakeA1Env(episode_length=8)))
pre.compiled.result()
placed = sharding.place(loop.fresh_start(pre).state)  # as loop.run places and splits it
key, k_reset = jax.random.split(placed.key)
env_state = sharding.shard_batch(pre.reset(jax.random.split(k_reset, config.num_envs)), config.num_envs)
before = len(compiles)
jax.block_until_ready(pre.iteration(placed.replace(key=key), env_state))
out["iteration_compiles"] = len(compiles) - before
scale = pre.iteration.fields["scale"]  # the per-slot field: split along the batch, as the env state
out["slot_field_devices"] = len(scale.sharding.device_set)
out["slot_field_split"] = scale.sharding.shard_shape(scale.shape) == (config.num_envs // 2,)

orig = sharding.shard_batch, sharding.replicate
sharding.shard_batch, sharding.replicate = (lambda t, b: t), (lambda t: t)  # one device
loop.sharding = sharding
single = next(loop.run(trainer, loop.fresh_start(trainer))).state
params_single = loop.host_copy(single.params)
out["train_max_diff"] = max(float(np.max(np.abs(a - b))) for a, b in zip(jax.tree.leaves(params_sharded), jax.tree.leaves(params_single)))
print(json.dumps(out))
