"""A robot whose simulation diverges does not poison its batch: in a sweep it is a fall with
finite metrics and a `diverged` count; in training its env is reset and counted, and the update
never sees a NaN."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fake_env import FakeA1Env

from envs.a1 import disturbance as D
from eval import rollout as eval_rollout
from eval import sweeps
from train import loop, rollout, update
from train.config import PPOConfig, TrainConfig

SCALARS = ("mean_vx", "mean_vy", "tracking_error", "lateral_deviation", "yaw_drift", "height_gain")


def _record(T, R, **fields):
    shapes = dict(v_body=(3,), w_z=(), pos=(3,), yaw=(), gravity=(3,), com_xy=(2,), q=(12,), q_ref=(12,), a=(12,),
                  k_hat=(12,), tau_comp=(12,), contact=(4,), alive=())
    base = {k: np.zeros((T, R) + s) for k, s in shapes.items()}
    base["alive"] = np.ones((T, R))
    base.update(fields)
    return eval_rollout.Record(**base)


def test_group_of_a_robot_that_diverges_by_hand():
    """4 steps of 0.5 s, no warmup; robot 1's state is NaN from step 2 on (the env's fall rule
    catches it one step late here: alive still 1 at step 2). Robot 1 walks at 1 m/s until then:
    mean v_x (1 + 1 + 0 + 0) / 4 = 0.5, tracking error of the 0.5 m/s command
    (0.5 + 0.5 + 0.5 + 0.5) / 4 = 0.5, fell at step 2 (t = 1.5 s), its path and heading held at step 1."""
    T, R = 4, 2
    v = np.zeros((T, R, 3))
    v[:, :, 0] = 1.0
    pos = np.zeros((T, R, 3))
    pos[:, :, 0] = np.arange(T)[:, None]
    pos[:, :, 1] = 0.1 * np.arange(T)[:, None]
    yaw = np.zeros((T, R))
    yaw[:, 1] = 0.2 * np.arange(T)
    alive = np.ones((T, R))
    alive[3, 1] = 0.0
    for x in (v, pos, yaw):
        x[2:, 1] = np.nan
    r = _record(T, R, v_body=v, pos=pos, yaw=yaw, alive=alive)
    cond = sweeps.Condition("c", D.none(), command=(0.5, 0.0, 0.0))
    g = sweeps.group(cond, "baseline", r, dt=0.5, warmup=0.0)
    for name in SCALARS:
        assert np.all(np.isfinite(g.per_robot[name])), name
    np.testing.assert_array_equal(g.per_robot["diverged"], [0.0, 1.0])
    np.testing.assert_array_equal(g.per_robot["fell"], [0.0, 1.0])
    np.testing.assert_allclose(g.per_robot["time_to_fall"], [np.inf, 1.5])
    np.testing.assert_allclose(g.per_robot["mean_vx"], [1.0, 0.5])
    np.testing.assert_allclose(g.per_robot["tracking_error"], [0.5, 0.5])
    np.testing.assert_allclose(g.per_robot["lateral_deviation"], [0.3, 0.1])
    np.testing.assert_allclose(g.per_robot["yaw_drift"], [0.0, 0.2])
    assert all(np.all(np.isfinite(x)) for x in g.mean_trace.values())
    row = sweeps.summary_row(g)
    assert row["diverged"] == 1 and row["fall_rate"] == 0.5
    for name in ("mean_vx", "tracking_error", "lateral_deviation", "yaw_drift"):
        assert np.isfinite(row[name]), name
    # a robot without a NaN: nothing changes, diverged 0
    g0 = sweeps.group(cond, "baseline", _record(T, R, v_body=np.ones((T, R, 3))), dt=0.5, warmup=0.0)
    np.testing.assert_array_equal(g0.per_robot["diverged"], 0.0)
    assert sweeps.summary_row(g0)["diverged"] == 0


def test_a_sweep_with_a_1e9_nm_leg_torque_counts_its_robots_as_fallen_and_diverged(sweep_policy):
    """Next to an undisturbed condition in one batch: the 1e9 Nm robots fall at once and diverge,
    every metric finite; the undisturbed robots' metrics are those of a run without them."""
    huge = sweeps.Condition("huge", D.leg_torque("FR", (1e9, 1e9, 1e9)), modes=("baseline", "proposed"))
    calm = sweeps.Condition("calm", D.none(), modes=("baseline",))
    kw = dict(num_robots=2, seconds=0.1, warmup=0.02, progress=False)
    calm_g, *huge_g = sweeps.run([calm, huge], sweep_policy, **kw)
    for g in huge_g:
        row = sweeps.summary_row(g)
        assert row["diverged"] == 2 and row["fall_rate"] == 1.0, row
        assert row["time_to_fall"] == pytest.approx(0.02)  # the first policy step
        for name in SCALARS:
            assert np.all(np.isfinite(g.per_robot[name])), (g.mode, name, g.per_robot[name])
        for name in ("mean_vx", "tracking_error", "lateral_deviation", "yaw_drift", "height_gain"):
            assert np.isfinite(row[name]), (name, row)
        assert all(np.all(np.isfinite(x)) for x in g.mean_trace.values())
    assert sweeps.summary_row(calm_g)["diverged"] == 0
    (alone,) = sweeps.run([calm], sweep_policy, **kw)
    for name, x in alone.per_robot.items():
        np.testing.assert_array_equal(calm_g.per_robot[name], x, err_msg=name)


NUM_ENVS, UNROLL, EPISODE = 4, 4, 6


def _diverging_trainer():
    config = TrainConfig(env_name="fake", num_envs=NUM_ENVS, num_timesteps=NUM_ENVS * UNROLL, episode_length=EPISODE,
                         output_dir="unused", ppo=PPOConfig(unroll_length=UNROLL, num_minibatches=2, num_epochs=2))
    return loop.make_trainer(config, FakeA1Env(episode_length=EPISODE, diverge_at=2))


def test_training_resets_and_counts_diverged_envs_and_the_update_sees_no_nan():
    """The fake env blows up at step 2 for the robots commanded forward: those steps are
    terminations, counted in step/diverged, zeroed; the envs restart; one iteration's
    metrics and parameters stay finite."""
    trainer = _diverging_trainer()
    start = loop.fresh_start(trainer)
    networks, ppo = trainer.networks, trainer.config.ppo

    @jax.jit
    def collect(state, key):
        env_state = trainer.env.reset(jax.random.split(key, NUM_ENVS))
        policy = rollout.make_behaviour_policy(networks, state.params, state.normalizer, ppo)
        final, data = rollout.collect(trainer.env, env_state, policy, key, UNROLL)
        batch = update.make_batch(state, data, networks, ppo)
        return env_state, final, data, batch, rollout.rollout_metrics(data)

    first, final, data, batch, m = collect(start.state, jax.random.PRNGKey(3))
    forward = np.asarray(first.pipeline_state["command"][:, 0] > 0)
    assert 0 < forward.sum() < NUM_ENVS  # some robots diverge, some do not
    diverged = np.asarray(data.extras["state_extras"]["diverged"])
    np.testing.assert_array_equal(diverged[1], forward)  # the step into step 2
    np.testing.assert_array_equal(diverged[0], 0.0)
    np.testing.assert_array_equal(diverged[2], 0.0)  # their new episodes blow up at step 2 again: unroll step 3
    assert diverged.sum() > 0 and float(m["step/diverged"]) == diverged.sum()
    np.testing.assert_array_equal(np.asarray(data.discount)[1], 1.0 - forward)  # a termination
    np.testing.assert_array_equal(np.asarray(data.extras["state_extras"]["truncation"])[1], 0.0)
    np.testing.assert_array_equal(np.asarray(data.extras["state_extras"]["episode_done"])[1], forward)
    for tree in (data, batch, m, final.obs, final.pipeline_state, final.info["episode_metrics"]):
        for x in jax.tree.leaves(tree):
            assert np.all(np.isfinite(np.asarray(x))), tree
    # reset after unroll step 1, then 2 more steps (0 if the new episode blew up again); the rest ran on
    want = np.where(diverged[3] > 0, 0, np.where(forward, 2, UNROLL))
    np.testing.assert_array_equal(np.asarray(final.info["step"]), want)

    progress = next(loop.run(trainer, start))
    assert progress.metrics["step/diverged"] >= 1
    assert all(np.isfinite(v) for v in progress.metrics.values()), progress.metrics
    for x in jax.tree.leaves((progress.state.params, progress.state.normalizer)):
        assert np.all(np.isfinite(np.asarray(x)))


def test_finite_transition_leaves_a_finite_unroll_alone():
    from brax.training import types

    obs = {"state": jnp.ones((2, 3, 5))}
    extras = {"state_extras": {"truncation": jnp.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])}, "policy_extras": {}}
    data = types.Transition(observation=obs, action=jnp.zeros((2, 3, 2)), reward=jnp.ones((2, 3)),
                            discount=jnp.ones((2, 3)), next_observation=obs, extras=extras)
    out = rollout.finite_transition(data)
    np.testing.assert_array_equal(out.extras["state_extras"]["diverged"], 0.0)
    np.testing.assert_array_equal(out.extras["state_extras"]["truncation"], extras["state_extras"]["truncation"])
    bad = data._replace(reward=data.reward.at[1, 2].set(jnp.inf),
                        observation={"state": obs["state"].at[0, 0, 4].set(jnp.nan)})
    out = rollout.finite_transition(bad)
    np.testing.assert_array_equal(out.extras["state_extras"]["diverged"], [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(out.discount, [[0.0, 1.0, 1.0], [1.0, 1.0, 0.0]])
    assert float(out.reward[1, 2]) == 0.0 and float(out.observation["state"][0, 0, 4]) == 0.0
