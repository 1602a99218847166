"""rl2ac_jax.policy: load what the trainer writes, act jitted and vmapped."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training.acme import running_statistics
from fake_env import Q_DEFAULT, FakeA1Env

from rl2ac_jax import checkpoint_io
from rl2ac_jax import policy as rl2ac_policy
from rl2ac_jax.checkpoint_io import CheckpointError
from train import checkpoint, evaluate, loop
from train.config import PPOConfig, TrainConfig
from train.state import NORMALIZED_KEYS

B = 3


@pytest.fixture(scope="module")
def trainer():
    config = TrainConfig(num_envs=4, ppo=PPOConfig(unroll_length=4, num_minibatches=2))
    return loop.make_trainer(config, FakeA1Env())


@pytest.fixture(scope="module")
def obs():
    env = FakeA1Env()
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), B))
    return states.obs  # {"state": [B, 45], "history": [B, 225], ...}


@pytest.fixture(scope="module")
def saved(trainer, obs, tmp_path_factory):
    """A checkpoint from the trainer's Checkpointer, with non-trivial normaliser statistics."""
    state = loop.fresh_start(trainer).state
    data = {k: 3.0 * obs[k] + 0.5 for k in NORMALIZED_KEYS}
    state = state.replace(normalizer=running_statistics.update(state.normalizer, data))
    out = tmp_path_factory.mktemp("run")
    meta = checkpoint.make_meta(trainer, 7, 112, 0.0, q_default=np.asarray(Q_DEFAULT).tolist())
    checkpoint.save(out, 7, state, meta)
    return out, state


@pytest.fixture(scope="module")
def loaded(saved):
    out, _ = saved
    return rl2ac_policy.load_policy(out)


def test_act_shapes_jit_and_vmap(loaded, obs):
    single = {k: v[0] for k, v in obs.items()}
    out = jax.jit(rl2ac_policy.act)(loaded, single)
    assert out.action.shape == out.q_ref.shape == out.q_r.shape == (12,)
    assert out.v_hat.shape == (3,) and out.z.shape == (16,)

    batched = jax.jit(jax.vmap(rl2ac_policy.act, in_axes=(None, 0)))(loaded, obs)
    assert batched.action.shape == (B, 12) and batched.z.shape == (B, 16)
    np.testing.assert_allclose(batched.action[0], out.action, rtol=1e-5, atol=1e-6)
    direct = rl2ac_policy.act(loaded, obs)  # leading axes also work without vmap
    np.testing.assert_allclose(direct.q_ref, batched.q_ref, rtol=1e-5, atol=1e-6)


def test_q_ref_is_q_r_plus_q_default(loaded, obs):
    out = rl2ac_policy.act(loaded, obs)
    np.testing.assert_allclose(out.q_ref, out.q_r + Q_DEFAULT, rtol=1e-6)


def test_q_default_can_be_passed_in(saved, obs):
    out, _ = saved
    policy = rl2ac_policy.load_policy(out, q_default=jnp.zeros(12))
    result = rl2ac_policy.act(policy, obs)
    np.testing.assert_array_equal(result.q_ref, result.q_r)
    with pytest.raises(ValueError, match="q_default"):
        rl2ac_policy.load_policy(out, q_default=jnp.zeros(3))


def test_act_matches_the_trainers_deterministic_policy(trainer, saved, loaded, obs):
    _, state = saved
    eval_policy = evaluate.make_eval_policy(trainer)((state.params, state.normalizer))
    action, _ = eval_policy(obs, jax.random.PRNGKey(0))
    np.testing.assert_allclose(rl2ac_policy.act(loaded, obs).action, action, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(loaded.obs_mean["state"], state.normalizer.mean["state"])


def test_export_keeps_the_policy_only(saved, loaded, obs, tmp_path):
    out, _ = saved
    small = checkpoint.export_policy(out, tmp_path / "rl2ac_a1")
    again = rl2ac_policy.load_policy(small)
    np.testing.assert_array_equal(
        rl2ac_policy.act(again, obs).action, rl2ac_policy.act(loaded, obs).action
    )
    tree, meta = checkpoint_io.restore(small)
    assert set(tree) == {"params", "normalizer"}  # no Adam moments, no key
    assert set(tree["params"]) == {"cenet", "actor"}  # no critic
    assert meta["iteration"] == 7


def test_missing_checkpoint_is_a_one_line_error(tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint") as error:
        rl2ac_policy.load_policy(tmp_path / "nope")
    assert "\n" not in str(error.value)


def test_default_checkpoint_path():
    path = rl2ac_policy.DEFAULT_CHECKPOINT
    assert isinstance(path, pathlib.Path)
    assert path.parts[-2:] == ("checkpoints", "rl2ac_a1")


def test_oracle_velocity_feeds_the_true_velocity_to_the_actor(trainer, saved, obs, tmp_path):
    """PPOConfig.oracle_velocity: the actor sees obs["velocity"] in v̂'s place, in the
    trainer's behaviour policy and in a loaded checkpoint; without it the actor ignores it."""
    import dataclasses

    from train import rollout

    _, state = saved
    moved = {**obs, "velocity": obs["velocity"] + jnp.array([0.7, -0.3, 0.2])}
    key = jax.random.PRNGKey(3)
    for oracle in (False, True):
        ppo = dataclasses.replace(trainer.config.ppo, oracle_velocity=oracle)
        policy = rollout.make_behaviour_policy(trainer.networks, state.params, state.normalizer, ppo)
        a0, e0 = policy(obs, key)
        a1, e1 = policy(moved, key)
        changed = float(jnp.max(jnp.abs(e0["loc"] - e1["loc"])))
        assert (changed > 1e-4) if oracle else (changed == 0.0), (oracle, changed)

    config = dataclasses.replace(trainer.config, ppo=dataclasses.replace(trainer.config.ppo, oracle_velocity=True))
    oracle_trainer = loop.make_trainer(config, FakeA1Env())
    meta = checkpoint.make_meta(oracle_trainer, 7, 112, 0.0, q_default=np.asarray(Q_DEFAULT).tolist())
    checkpoint.save(tmp_path, 7, state, meta)
    loaded = rl2ac_policy.load_policy(tmp_path)
    assert loaded.oracle_velocity
    deterministic = evaluate.make_eval_policy(oracle_trainer)((state.params, state.normalizer))
    loc, _ = deterministic(moved, key)
    np.testing.assert_allclose(jax.vmap(rl2ac_policy.act, in_axes=(None, 0))(loaded, moved).action,
                               loc, atol=1e-5)
    plain = jax.vmap(rl2ac_policy.act, in_axes=(None, 0))(rl2ac_policy.load_policy(saved[0]), moved)
    assert float(jnp.max(jnp.abs(plain.action - loc))) > 1e-4
