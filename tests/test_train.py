"""The PPO + CENet trainer on the fake env: one iteration, checkpoints, the CLI and --resume."""

import dataclasses
import json
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fake_env import FakeA1Env, FakeGrid

import train.__main__ as cli
from rl2ac_jax import checkpoint_io
from train import checkpoint, curriculum_state, environment, loop, rollout, update
from train.config import ConfigError, PPOConfig, TrainConfig

NUM_ENVS, UNROLL = 4, 4
STEPS = NUM_ENVS * UNROLL  # env steps per iteration
EPISODE = 6  # policy steps: episodes end (truncate) inside the unrolls


def fake_env(**kwargs) -> FakeA1Env:
    return FakeA1Env(episode_length=EPISODE, **kwargs)


def small_config(**overrides) -> TrainConfig:
    config = TrainConfig(
        env_name="fake",
        num_envs=NUM_ENVS,
        num_timesteps=STEPS,
        episode_length=EPISODE,
        output_dir="unused",
        checkpoint_interval=1,
        log_interval=1,
        ppo=PPOConfig(unroll_length=UNROLL, num_minibatches=2, num_epochs=2, network_dtype="float32"),
    )
    return dataclasses.replace(config, **overrides)


def cli_args(output_dir, iterations: int, *extra: str) -> list[str]:
    return [
        "--num-envs", str(NUM_ENVS), "--ppo.unroll-length", str(UNROLL),
        "--ppo.num-minibatches", "2", "--ppo.num-epochs", "2", "--episode-length", str(EPISODE),
        "--num-timesteps", str(iterations * STEPS), "--output-dir", str(output_dir),
        "--checkpoint-interval", "1", "--log-interval", "1", *extra,
    ]


def leaves_equal(a, b) -> bool:
    a_leaves, b_leaves = jax.tree.leaves(a), jax.tree.leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    return all(
        np.asarray(x).dtype == np.asarray(y).dtype and np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(a_leaves, b_leaves)
    )


@pytest.fixture(scope="module")
def trainer():
    return loop.make_trainer(small_config(), fake_env())  # "auto": the env's training_env


@pytest.fixture(scope="module")
def trained(trainer):
    """(initial params on the host, Progress after one iteration)."""
    start = loop.fresh_start(trainer)
    initial = loop.host_copy(start.state.params)
    progress = next(loop.run(trainer, start))
    return initial, progress


def test_one_iteration_runs_and_changes_parameters(trained):
    initial, progress = trained
    assert progress.iteration == 1 and progress.env_steps == STEPS
    for name in ("cenet", "actor", "critic"):
        before, after = getattr(initial, name), getattr(progress.state.params, name)
        changed = jax.tree.map(lambda x, y: not np.array_equal(x, np.asarray(y)), before, after)
        assert all(jax.tree.leaves(changed)), name
    metrics = progress.metrics
    assert all(np.isfinite(v) for v in metrics.values()), metrics
    for name in ("loss/policy", "loss/value", "loss/cenet", "cenet/q_next", "ppo/learning_rate",
                 "episode/reward", "reward/tracking", "reward/action_rate"):
        assert name in metrics


def test_first_minibatch_is_on_policy():
    """With the collection-time params, the PPO ratio is exactly 1 and the KL 0.

    Also the other batching path: brax's EpisodeWrapper + AutoResetWrapper around a plain env.
    """
    trainer = loop.make_trainer(small_config(wrapper="brax"), fake_env(auto_reset=False))
    state = loop.fresh_start(trainer).state
    networks, ppo = trainer.networks, trainer.config.ppo
    unroll = 8  # past the 6-step episode limit, so some steps are `done`

    @jax.jit
    def first_step_metrics(state, key):
        env_state = trainer.env.reset(jax.random.split(key, NUM_ENVS))
        policy = rollout.make_behaviour_policy(networks, state.params, state.normalizer, ppo)
        _, data = rollout.collect(trainer.env, env_state, policy, key, unroll)
        batch = update.make_batch(state, data, networks, ppo)
        _, metrics = update.losses.loss(state.params, batch, networks, ppo)
        return metrics, batch, data

    metrics, batch, data = first_step_metrics(state, jax.random.PRNGKey(5))
    np.testing.assert_allclose(metrics["ppo/approx_kl"], 0.0, atol=2e-4)  # brax adds 1e-5 / dim
    assert metrics["ppo/clip_fraction"] == 0.0
    # The CENet mask is 1 - done, [T, B] flattened: the episode-ending steps are masked.
    done = np.asarray(1.0 - data.discount)
    np.testing.assert_array_equal(batch.mask, 1.0 - done.reshape(-1))
    assert done[5].all() and done.sum() == NUM_ENVS  # step 6 of every episode


def test_checkpoint_round_trip_is_exact(trainer, trained, tmp_path):
    _, progress = trained
    state = progress.state
    meta = checkpoint.make_meta(trainer, progress.iteration, progress.env_steps, 1.5)
    checkpoint.save(tmp_path, progress.iteration, state, meta)

    target = loop.fresh_start(trainer).state
    start, meta_back = checkpoint.restore(tmp_path, target)
    assert leaves_equal(start.state, state)  # params, Adam moments, lr, normaliser, key
    assert leaves_equal(start.state.opt_state, state.opt_state)
    np.testing.assert_array_equal(start.state.key, state.key)
    assert (start.iteration, start.env_steps) == (1, STEPS)
    assert meta_back["config"]["num_envs"] == NUM_ENVS and meta_back["seed"] == 0
    assert meta_back["wall_time_s"] == 1.5 and meta_back["device"]


def test_missing_and_corrupt_checkpoints_give_one_line_errors(trainer, trained, tmp_path):
    target = loop.abstract_state(trainer)
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.restore(tmp_path / "nothing", target)
    tmp_path.joinpath("empty").mkdir()
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint in"):
        checkpoint.restore(tmp_path / "empty", target)

    _, progress = trained
    meta = checkpoint.make_meta(trainer, 1, STEPS, 0.0)
    step_dir = checkpoint.save(tmp_path / "run", 1, progress.state, meta)
    for f in (step_dir / checkpoint_io.STATE_ITEM).rglob("*"):
        if f.is_file():
            f.write_bytes(b"garbage")
    with pytest.raises(checkpoint.CheckpointError) as error:
        checkpoint.restore(tmp_path / "run", target)
    assert "\n" not in str(error.value) and "cannot restore" in str(error.value)
    (step_dir / checkpoint_io.META_ITEM / checkpoint_io.META_FILE).write_text("{not json")
    with pytest.raises(checkpoint.CheckpointError, match="metadata"):
        checkpoint_io.read_meta(step_dir)


def test_checkpoint_of_other_networks_is_refused(trainer, trained, tmp_path):
    _, progress = trained
    checkpoint.save(tmp_path, 1, progress.state, checkpoint.make_meta(trainer, 1, STEPS, 0.0))
    other = loop.make_trainer(
        small_config(networks=dataclasses.replace(small_config().networks, actor_hidden=(8,))),
        fake_env(),
    )
    with pytest.raises(checkpoint.CheckpointError, match="cannot restore"):
        checkpoint.restore(tmp_path, loop.abstract_state(other))


def _spy_on_starts(monkeypatch) -> list:
    """Records (iteration, env_steps, host state) of each Start that loop.run is given."""
    starts, real_run = [], loop.run

    def spy(trainer, start):
        starts.append((start.iteration, start.env_steps, loop.host_copy(start.state)))
        return real_run(trainer, start)

    monkeypatch.setattr(loop, "run", spy)
    return starts


def test_cli_trains_then_resumes_the_step_count(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    assert cli.main(cli_args(out, 2, "--eval-interval", "2"), env=fake_env()) == 0
    root = out / checkpoint_io.CHECKPOINTS_SUBDIR
    assert sorted(checkpoint_io.step_folders(root)) == [1, 2]
    assert json.loads((out / "config.json").read_text())["num_envs"] == NUM_ENVS
    assert list((out / cli.TENSORBOARD_SUBDIR).glob("events.out.tfevents.*"))
    saved, meta = checkpoint_io.restore(root / "2")
    assert (meta["iteration"], meta["env_steps"]) == (2, 2 * STEPS)
    assert meta["policy"]["q_default"] == pytest.approx(np.asarray(FakeA1Env().q_default).tolist())

    starts = _spy_on_starts(monkeypatch)
    assert cli.main(cli_args(out, 3, "--resume"), env=fake_env()) == 0
    ((iteration, env_steps, state),) = starts
    assert (iteration, env_steps) == (2, 2 * STEPS)
    # The resumed run starts from exactly the newest checkpoint's parameters.
    assert leaves_equal(saved["params"], _params_dict(state))
    _, meta3 = checkpoint_io.restore(root)
    assert (meta3["iteration"], meta3["env_steps"]) == (3, 3 * STEPS)
    assert meta3["wall_time_s"] > meta["wall_time_s"]

    # Training again into a folder that holds checkpoints needs --resume.
    assert cli.main(cli_args(out, 3), env=fake_env()) == 2
    assert "pass --resume" in capsys.readouterr().err


def test_cli_init_from_warm_starts_a_new_run(tmp_path, monkeypatch, capsys):
    """--init-from: the other run's newest state, this run's counters and folder from 0."""
    src = tmp_path / "flat"
    assert cli.main(cli_args(src, 2), env=fake_env()) == 0
    saved, _ = checkpoint_io.restore(src / checkpoint_io.CHECKPOINTS_SUBDIR / "2")
    starts = _spy_on_starts(monkeypatch)
    out = tmp_path / "rough"
    assert cli.main(cli_args(out, 1, "--init-from", str(src)), env=fake_env()) == 0
    ((iteration, env_steps, state),) = starts
    assert (iteration, env_steps) == (0, 0)
    assert leaves_equal(saved["params"], _params_dict(state))
    _, meta = checkpoint_io.restore(out / checkpoint_io.CHECKPOINTS_SUBDIR)
    assert (meta["iteration"], meta["env_steps"]) == (1, STEPS)
    assert meta["config"]["init_from"] == str(src)
    capsys.readouterr()
    # a missing source, and --init-from with --resume, are one-line errors
    assert cli.main(cli_args(tmp_path / "x", 1, "--init-from", str(tmp_path / "none")), env=fake_env()) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert cli.main(cli_args(out, 2, "--resume", "--init-from", str(src)), env=fake_env()) == 2
    assert "exclude each other" in capsys.readouterr().err


def test_resume_puts_each_robot_back_on_its_curriculum_tile(tmp_path, capsys):
    """The curriculum's tiles go into each checkpoint's JSON; --resume starts every robot there
    (legged_gym draws them anew and the robots climb back for dozens of iterations)."""
    out = tmp_path / "run"
    curriculum_env = lambda: fake_env(terrain="rough", curriculum=True)  # noqa: E731
    assert cli.main(cli_args(out, 2), env=curriculum_env()) == 0
    _, meta = checkpoint_io.restore(out / checkpoint_io.CHECKPOINTS_SUBDIR / "2")
    entry = meta[curriculum_state.META_KEY]
    assert (entry["types"], entry["levels"]) == (list(FakeGrid().types), FakeGrid().levels)
    saved = np.asarray(entry["tiles"])
    assert saved.shape == (NUM_ENVS, 2)
    assert (saved[:, 0] >= 1).all()  # 8 steps of 6-step episodes: every robot moved up once
    capsys.readouterr()
    assert cli.main(cli_args(out, 3, "--resume"), env=curriculum_env()) == 0
    assert f"terrain levels of {NUM_ENVS} robots kept" in capsys.readouterr().out
    _, meta3 = checkpoint_io.restore(out / checkpoint_io.CHECKPOINTS_SUBDIR / "3")
    resumed = np.asarray(meta3[curriculum_state.META_KEY]["tiles"])
    # 4 steps after the resume no episode has ended: every robot is still on its saved tile
    np.testing.assert_array_equal(resumed, saved)
    # a flat-ground run writes no entry
    assert cli.main(cli_args(tmp_path / "flat", 1), env=fake_env()) == 0
    _, flat = checkpoint_io.restore(tmp_path / "flat" / checkpoint_io.CHECKPOINTS_SUBDIR)
    assert curriculum_state.META_KEY not in flat


def test_curriculum_tiles_are_kept_resampled_or_refused():
    grid = {"types": ["rough", "stairs_up"], "levels": 10}
    tiles = [[3, 0], [7, 1], [9, 1]]
    entry = {**grid, "tiles": tiles}
    kept, note = curriculum_state.restore_tiles(entry, grid, 3)
    np.testing.assert_array_equal(kept, tiles)
    assert kept.dtype == np.int32 and "kept" in note and "6.33" in note
    more, note = curriculum_state.restore_tiles(entry, grid, 64, seed=1)
    assert more.shape == (64, 2) and "resampled from 3 robots" in note
    assert {tuple(t) for t in more.tolist()} == {tuple(t) for t in tiles}  # the same tiles
    again, _ = curriculum_state.restore_tiles(entry, grid, 64, seed=1)
    np.testing.assert_array_equal(again, more)  # seeded
    for other, why in [
        ({**grid, "types": ["rough", "slope_up"]}, "is not this run's"),
        ({**grid, "levels": 8}, "is not this run's"),
    ]:
        refused, note = curriculum_state.restore_tiles(entry, other, 3)
        assert refused is None and why in note
    bad, note = curriculum_state.restore_tiles({**grid, "tiles": [[10, 0]]}, grid, 3)
    assert bad is None and "out of range" in note
    none, note = curriculum_state.restore_tiles(None, grid, 3)
    assert none is None and "holds no curriculum tiles" in note
    assert curriculum_state.restore_tiles(entry, None, 3) == (None, "")  # no curriculum now


def _params_dict(state) -> dict:
    params = state.params
    return {"actor": params.actor, "cenet": params.cenet, "critic": params.critic}


def test_cli_reports_a_corrupt_checkpoint_on_one_line(tmp_path, capsys):
    step_dir = tmp_path / checkpoint_io.CHECKPOINTS_SUBDIR / "4" / checkpoint_io.STATE_ITEM
    step_dir.mkdir(parents=True)
    (step_dir / "_METADATA").write_text("garbage")
    (step_dir.parent / checkpoint_io.META_ITEM).mkdir()
    (step_dir.parent / checkpoint_io.META_ITEM / checkpoint_io.META_FILE).write_text(
        json.dumps({"iteration": 4, "env_steps": 64})
    )
    code = cli.main(cli_args(tmp_path, 5, "--resume"), env=fake_env())
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("error: cannot restore checkpoint") and "\n" not in err


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["--num-envs", "0"], "num_envs must be positive"),
        (["--num-envs", "x"], "--num-envs"),
        (["--no-such-flag", "1"], "Unrecognized"),
        (["--ppo.discount", "1.5"], "discount"),
        (["--resume"], "no checkpoint"),
    ],
)
def test_cli_bad_arguments_exit_2_with_one_line(argv, expected, tmp_path, capsys):
    code = cli.main([*argv, "--output-dir", str(tmp_path / "o")], env=FakeA1Env())
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("error: ") and "\n" not in err and expected in err, err


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: TrainConfig(num_envs=0), "num_envs"),
        (lambda: TrainConfig(num_timesteps=-1), "num_timesteps"),
        (lambda: TrainConfig(checkpoint_interval=0), "checkpoint_interval"),
        (lambda: PPOConfig(num_minibatches=0), "num_minibatches"),
        (lambda: PPOConfig(learning_rate=0.0), "learning_rate"),
        (lambda: PPOConfig(gae_lambda=1.5), "gae_lambda"),
        (lambda: TrainConfig(num_envs=3, ppo=PPOConfig(unroll_length=1)), "num_minibatches"),
        (lambda: TrainConfig(physics="isaac"), "physics"),
        (lambda: PPOConfig(network_dtype="float16"), "network_dtype"),
        (lambda: TrainConfig(warmup_envs=8192), "warmup_steps"),
        (lambda: TrainConfig(warmup_steps=10**6), "need warmup_envs"),
        (lambda: TrainConfig(warmup_envs=100, warmup_steps=10**6, warmup_minibatches=7), "warmup's 7 minibatches"),
        (lambda: TrainConfig(warmup_envs=-1), "must be >= 0"),
        (lambda: TrainConfig(terrain="rough", env=dataclasses.replace(
            TrainConfig().env, terrain=dataclasses.replace(TrainConfig().env.terrain, curriculum=True)),
            warmup_envs=8, warmup_steps=10**6), "curriculum"),
    ],
)
def test_bad_config_values_raise(make, field):
    with pytest.raises(ValueError, match=field) as error:
        make()
    assert "\n" not in str(error.value)
    assert isinstance(error.value, ConfigError)


def test_physics_preset_builds_the_a1_env_at_legged_gyms_5_ms_and_env_kwargs_win(capsys):
    env = environment.make_env(TrainConfig())  # the default: legged_gym's 5 ms x 4, Newton 4, line search 3
    assert (env.config.sim.dt, env.config.sim.n_substeps, env.config.sim.solver_iterations) == (0.005, 4, 4)
    assert env.config.sim.ls_iterations == 3
    assert env.dt == pytest.approx(0.02)  # the policy still runs at 50 Hz
    assert "deprecated" not in capsys.readouterr().err
    env = environment.make_env(TrainConfig(env_kwargs={"n_substeps": 2, "sim_dt": 0.01}))
    assert (env.config.sim.dt, env.config.sim.n_substeps, env.config.sim.solver_iterations) == (0.01, 2, 4)
    assert "--env-kwargs with rl2ac_a1's flat names is deprecated; use --env.<group>.<field>" in capsys.readouterr().err
    env = environment.make_env(TrainConfig(physics="env"))
    assert (env.config.sim.dt, env.config.sim.n_substeps) == (0.001, 20)
    assert TrainConfig(env_name="fake").env_arguments() == {}  # presets are the A1 env's only


def test_env_flags_follow_the_config_groups_and_the_shorthands_do_not_conflict_with_them():
    """`--env.<group>.<field>` flags reach the built env's EnvConfig; --physics env and --terrain
    refuse --env.* flags that say otherwise, in one line."""
    config = cli.parse_args(["--env.sim.dt", "0.01", "--env.sim.n-substeps", "2", "--env.reward.tracking-sigma", "0.1",
                             "--env.terrain.kind", "rough", "--env.terrain.curriculum", "--env.commands.x", "-0.5", "0.5",
                             "--env.law", "pd"])
    env_config = config.env_config()
    assert (env_config.sim.dt, env_config.sim.n_substeps, env_config.sim.solver_iterations) == (0.01, 2, 4)
    assert env_config.reward.tracking_sigma == 0.1 and env_config.commands.x == (-0.5, 0.5)
    assert env_config.terrain.kind == "rough" and env_config.terrain.curriculum
    assert config.env_arguments() == {"config": env_config}
    # the shorthand --terrain sets the kind; the flat env_kwargs still reach their fields
    short = TrainConfig(terrain="stairs", env_kwargs={"reward_tracking_sigma": 0.2}).env_config()
    assert short.terrain.kind == "stairs" and short.reward.tracking_sigma == 0.2 and short.sim.dt == 0.005
    for argv, match in ((["--physics", "env", "--env.sim.dt", "0.01"], "either --physics env or --env.sim"),
                        (["--terrain", "rough", "--env.terrain.kind", "stairs"], "pass one of --terrain"),
                        (["--env-name", "fake", "--env.sim.dt", "0.01"], "takes --env-kwargs"),
                        (["--env.sim.dt", "-1"], r"EnvConfig\.sim\.dt=-1\.0: must be > 0"),
                        (["--env-kwargs", "sim_dtt", "0.01"], "unknown config field 'sim_dtt'")):
        with pytest.raises(ConfigError, match=match) as error:
            cli.parse_args(argv)
        assert "\n" not in str(error.value)


def test_env_contract_is_checked():
    class NoPrivileged(FakeA1Env):
        @property
        def observation_size(self):
            return {k: v for k, v in super().observation_size.items() if k != "privileged"}

    with pytest.raises(ConfigError, match="privileged"):
        loop.make_trainer(small_config(), NoPrivileged(episode_length=EPISODE))
    with pytest.raises(ConfigError, match="episode_length"):
        loop.make_trainer(small_config(), FakeA1Env(episode_length=EPISODE + 1))


def test_unknown_env_name(monkeypatch):
    monkeypatch.setattr(environment.importlib, "import_module", lambda name: None)
    with pytest.raises(ConfigError, match="unknown environment"):
        environment.make_env(small_config(env_name="no_such_env"))


def test_episode_stats_of_a_self_resetting_env():
    config = small_config()
    env = environment.env_wrap(fake_env(), config, jax.random.PRNGKey(0))
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(1), config.num_envs))
    step = jax.jit(env.step)
    lengths, done = [], []
    for _ in range(EPISODE + 2):
        state = step(state, jnp.zeros((config.num_envs, 12)))
        lengths.append(np.asarray(state.info["episode_metrics"]["length"]))
        done.append(np.asarray(state.info["episode_done"]))
    np.testing.assert_array_equal(np.stack(lengths)[:, 0], [1, 2, 3, 4, 5, 6, 1, 2])
    np.testing.assert_array_equal(np.stack(done)[:, 0], [0, 0, 0, 0, 0, 1, 0, 0])
    assert "reward/tracking" in state.info["episode_metrics"]


def test_steps_and_iterations():
    config = small_config(num_timesteps=STEPS * 2 + 1)
    assert config.steps_per_iteration == STEPS
    assert config.num_iterations == 3  # rounded up


def test_time_limit_stops_with_a_checkpoint(tmp_path, capsys):
    out = tmp_path / "run"
    # A limit of 1e-9 s is passed by the first iteration: it must stop there, checkpointed,
    # although num_timesteps asks for 5 iterations.
    assert cli.main(cli_args(out, 5, "--time-limit-s", "1e-9"), env=fake_env()) == 0
    root = out / checkpoint_io.CHECKPOINTS_SUBDIR
    assert sorted(checkpoint_io.step_folders(root)) == [1]
    assert "time limit" in capsys.readouterr().out
    assert cli.main(cli_args(tmp_path / "bad", 1, "--time-limit-s", "-1"), env=fake_env()) == 2


def test_time_limit_counts_wall_time_not_only_iterations(tmp_path, monkeypatch):
    """The limit is on the run's wall time: compile, evals and checkpoint writes count. A clock
    that moves 1000 s per reading passes a 500 s limit at the first iteration, whose own
    seconds are far below it."""
    ticks = iter(range(0, 10**6, 1000))
    monkeypatch.setattr(cli, "_clock", lambda: float(next(ticks)))
    out = tmp_path / "run"
    assert cli.main(cli_args(out, 5, "--time-limit-s", "500"), env=fake_env()) == 0
    assert sorted(checkpoint_io.step_folders(out / checkpoint_io.CHECKPOINTS_SUBDIR)) == [1]


def test_rollout_metrics_report_why_episodes_ended():
    """termination/<rule> and episode/fall: fractions of the finished episodes, from the
    per-episode sums of the env's 0/1 metrics; unfinished episodes do not count."""
    from brax.training import types

    done = jnp.array([[0.0, 1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0]])  # [T, B]: 3 finished
    episode = {
        "sum_reward": jnp.ones((2, 4)),
        "length": jnp.full((2, 4), 10.0),
        "fall": jnp.array([[1.0, 1.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0]]),  # 2 of the finished fell
        "termination/tilt": jnp.array([[0.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0]]),
        "termination/height": jnp.array([[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]]),
        "vx": jnp.full((2, 4), 0.3),
    }
    extras = {"state_extras": {"episode_done": done, "episode_metrics": episode, "truncation": jnp.zeros((2, 4))}}
    reward = jnp.array([[0.0, 0.5, 0.0, 0.0], [0.2, 0.0, 0.0, 0.1]])  # 3 of 8 steps carry a signal
    data = types.Transition(observation=None, action=None, reward=reward,
                            discount=None, next_observation=None, extras=extras)
    m = rollout.rollout_metrics(data)
    np.testing.assert_allclose(float(m["step/reward_positive"]), 3 / 8)
    np.testing.assert_allclose(float(m["step/reward"]), 0.8 / 8)
    assert float(m["episode/count"]) == 3
    np.testing.assert_allclose(float(m["episode/fall"]), 2 / 3)
    np.testing.assert_allclose(float(m["termination/tilt"]), 1 / 3)
    np.testing.assert_allclose(float(m["termination/height"]), 1 / 3)
    assert "vx" not in m and "termination/vx" not in m
    assert "terrain/level" not in m  # an env without the metric


def test_rollout_metrics_mean_terrain_level_of_all_robots():
    """terrain/level: every robot's level in its current episode (sum / length), finished or
    not, averaged over the unroll; a robot whose episode ended restarts its sum."""
    from brax.training import types

    length = jnp.array([[3.0, 5.0], [1.0, 6.0]])  # robot 0 began a new episode at t = 1
    level = jnp.array([[2.0, 7.0], [3.0, 7.0]])  # robot 0 moved from level 2 up to 3
    episode = {"sum_reward": jnp.zeros((2, 2)), "length": length, "terrain_level": level * length}
    on_stairs = jnp.array([[1.0, 0.0], [1.0, 0.0]]) * length  # robot 0 on stairs_up, robot 1 on rough
    for kind, on in (("stairs_up", on_stairs), ("rough", length - on_stairs), ("slope_up", 0 * length)):
        episode[f"terrain_on/{kind}"], episode[f"terrain_level/{kind}"] = on, on * level
    done = jnp.array([[1.0, 0.0], [0.0, 0.0]])
    extras = {"state_extras": {"episode_done": done, "episode_metrics": episode, "truncation": jnp.zeros((2, 2))}}
    data = types.Transition(observation=None, action=None, reward=jnp.zeros((2, 2)),
                            discount=None, next_observation=None, extras=extras)
    m = rollout.rollout_metrics(data)
    np.testing.assert_allclose(float(m["terrain/level"]), (2 + 7 + 3 + 7) / 4, rtol=1e-6)
    np.testing.assert_allclose(float(m["terrain/level/stairs_up"]), (2 + 3) / 2, rtol=1e-6)  # per type
    np.testing.assert_allclose(float(m["terrain/level/rough"]), 7.0, rtol=1e-6)
    assert float(m["terrain/level/slope_up"]) == 0.0  # no robot on that type


def test_rollout_metrics_fall_rate_per_terrain_type():
    """terrain/fall/<type>: falls among the episodes that ended on that type."""
    from brax.training import types

    length = jnp.array([[1.0, 1.0, 1.0], [1.0, 2.0, 2.0]])  # [T=2, B=3]
    stairs = jnp.array([1.0, 1.0, 0.0])  # robots 0, 1 on stairs_up, robot 2 on rough
    episode = {"sum_reward": jnp.zeros((2, 3)), "length": length, "terrain_level": length,
               "fall": jnp.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])}
    for kind, on in (("stairs_up", stairs), ("rough", 1.0 - stairs), ("slope_up", 0.0 * stairs)):
        episode[f"terrain_on/{kind}"] = on * length
        episode[f"terrain_level/{kind}"] = on * length
    done = jnp.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])  # robot 0 fell at t 0; 1 ended upright; 2 fell
    extras = {"state_extras": {"episode_done": done, "episode_metrics": episode, "truncation": jnp.zeros((2, 3))}}
    data = types.Transition(observation=None, action=None, reward=jnp.zeros((2, 3)),
                            discount=None, next_observation=None, extras=extras)
    m = rollout.rollout_metrics(data)
    np.testing.assert_allclose(float(m["terrain/fall/stairs_up"]), 0.5, rtol=1e-6)
    np.testing.assert_allclose(float(m["terrain/fall/rough"]), 1.0, rtol=1e-6)
    assert float(m["terrain/fall/slope_up"]) == 0.0  # no episode ended there
    np.testing.assert_allclose(float(m["episode/fall"]), 2 / 3, rtol=1e-6)


def test_snapshots_keep_the_policy_at_the_first_iteration_past_each_step_count(tmp_path):
    """--snapshot-steps: the policy part of the iteration that first reaches each count is kept
    under snapshots/<env steps>/, loadable as a policy, beside the rotating checkpoints
    (--keep-checkpoints 1 keeps only the newest), and a resume does not write it again."""
    from rl2ac_jax import policy as policy_lib

    out = tmp_path / "run"
    # STEPS per iteration: STEPS + 1 is first reached by iteration 2, 3 * STEPS by iteration 3.
    flags = ("--keep-checkpoints", "1", "--checkpoint-interval", "100",
             "--snapshot-steps", str(STEPS + 1), str(3 * STEPS))
    assert cli.main(cli_args(out, 3, *flags), env=fake_env()) == 0
    snaps = sorted(p.name for p in (out / checkpoint.SNAPSHOTS_SUBDIR).iterdir())
    assert snaps == [f"{2 * STEPS:010d}", f"{3 * STEPS:010d}"]
    assert sorted(checkpoint_io.step_folders(out / checkpoint_io.CHECKPOINTS_SUBDIR)) == [3]
    tree, meta = checkpoint_io.restore(out / checkpoint.SNAPSHOTS_SUBDIR / snaps[0])
    assert (meta["iteration"], meta["env_steps"]) == (2, 2 * STEPS)
    assert set(tree["params"]) == {"cenet", "actor"}  # the policy part: no critic, no Adam
    policy_lib.load_policy(out / checkpoint.SNAPSHOTS_SUBDIR / snaps[0])
    assert cli.main(cli_args(out, 4, "--resume", *flags), env=fake_env()) == 0
    assert sorted(p.name for p in (out / checkpoint.SNAPSHOTS_SUBDIR).iterdir()) == snaps
    assert cli.main(cli_args(tmp_path / "bad", 1, "--snapshot-steps", "0"), env=fake_env()) == 2


def test_one_iteration_in_bfloat16_networks_keeps_float32_state_and_learns_close_to_float32(trained):
    """ppo.network_dtype "bfloat16": the same start, the same rollout keys; parameters and
    optimizer state stay float32, and one iteration moves them about as far as float32 does."""
    initial, progress32 = trained
    trainer16 = loop.make_trainer(small_config(ppo=dataclasses.replace(small_config().ppo, network_dtype="bfloat16")),
                                  fake_env())
    start = loop.fresh_start(trainer16)
    assert leaves_equal(loop.host_copy(start.state.params), initial)  # init does not depend on the dtype
    progress16 = next(loop.run(trainer16, start))
    p16, p32 = (jax.tree.leaves(loop.host_copy(p.state.params)) for p in (progress16, progress32))
    assert all(x.dtype == np.float32 for x in p16)
    assert all(x.dtype == np.float32 for x in jax.tree.leaves(loop.host_copy(progress16.state.opt_state))
               if np.issubdtype(x.dtype, np.floating))
    step16 = np.concatenate([np.ravel(a - b) for a, b in zip(p16, jax.tree.leaves(initial))])
    step32 = np.concatenate([np.ravel(a - b) for a, b in zip(p32, jax.tree.leaves(initial))])
    assert not np.array_equal(step16, step32)
    cos = step16 @ step32 / (np.linalg.norm(step16) * np.linalg.norm(step32))
    assert cos > 0.9, cos
    # the in-training walking check acts as the shipped policy does: in float32, exactly
    from train import evaluate

    obs = trainer16.reset(jax.random.split(jax.random.PRNGKey(3), NUM_ENVS)).obs
    policy_params = (progress16.state.params, progress16.state.normalizer)
    act16 = evaluate.make_eval_policy(trainer16)(policy_params)(obs, None)[0]
    act32 = evaluate.make_eval_policy(loop.make_trainer(small_config(), fake_env()))(policy_params)(obs, None)[0]
    assert act16.dtype == jnp.float32
    np.testing.assert_array_equal(act16, act32)


def test_a_resumed_run_calls_the_fresh_runs_programs(tmp_path, trainer):
    """sharding.place puts a fresh state where a restored one is (committed to the device), so
    --resume lowers the iteration to the fresh run's program and finds it in the compilation
    cache (an uncommitted fresh state lowers to another: a resumed link compiled anew)."""
    from rl2ac_jax import sharding

    assert cli.main(cli_args(tmp_path / "run", 1), env=fake_env()) == 0
    resumed = dataclasses.replace(trainer, config=small_config(output_dir=str(tmp_path / "run"), resume=True))
    restored, _ = cli.prepare_start(resumed)
    fresh = loop.fresh_start(trainer)

    def program(state):
        env_state = trainer.reset(jax.random.split(state.key, NUM_ENVS))
        return trainer.iteration.lower(state, env_state).as_text()

    assert program(sharding.place(fresh.state)) == program(sharding.place(restored.state))
    assert program(fresh.state) != program(restored.state)  # what place is for


def test_a_precompiled_iteration_compiles_nothing_at_the_first_call():
    """loop.precompile compiles the iteration in the background from abstract arguments with the
    shardings run gives it, so the first jitted call finds the executable: no compile there (and
    one without it, what the count would miss); a fresh and a resumed run take the same path."""
    from rl2ac_jax import sharding

    count = {"on": False, "n": 0}

    def listener(name, secs, **kwargs):
        count["n"] += count["on"] and name == "/jax/core/compile/backend_compile_duration"

    def first_call(precompiled: bool) -> int:
        trainer = loop.make_trainer(small_config(), fake_env())
        if precompiled:
            trainer = loop.precompile(trainer)
            trainer.compiled.result()
        state = sharding.place(loop.fresh_start(trainer).state)  # as run places it
        key, k_reset = jax.random.split(state.key)
        env_state = trainer.reset(jax.random.split(k_reset, NUM_ENVS))
        count["on"], before = True, count["n"]
        try:
            jax.block_until_ready(trainer.iteration(state.replace(key=key), env_state))
        finally:
            count["on"] = False
        return count["n"] - before

    jax.monitoring.register_event_duration_secs_listener(listener)
    cache = jax.config.jax_enable_compilation_cache
    jax.config.update("jax_enable_compilation_cache", False)  # a disk hit would hide the second compile
    try:
        assert first_call(precompiled=True) == 0
        assert first_call(precompiled=False) == 1
        trainer = loop.precompile(loop.make_trainer(small_config(), fake_env()))
        progress = next(loop.run(trainer, loop.fresh_start(trainer)))  # run waits for it and uses it
        assert trainer.compiled.done() and np.isfinite(progress.metrics["ppo/approx_kl"])
    finally:
        jax.config.update("jax_enable_compilation_cache", cache)
        jax.monitoring.unregister_event_duration_listener(listener)


WARMUP_ENVS = NUM_ENVS // 2
WARMUP_STEPS = 2 * WARMUP_ENVS * UNROLL  # two warmup iterations


def test_a_warmup_trains_the_smaller_batch_first_then_num_envs():
    """--warmup-envs: the warmup's iterations (half the envs, the minibatch count that keeps the
    minibatch size) up to warmup_steps, then num_envs from the warmup's state, whose iteration
    was compiled in the background meanwhile."""
    config = small_config(num_timesteps=WARMUP_STEPS + 2 * STEPS, warmup_envs=WARMUP_ENVS,
                          warmup_steps=WARMUP_STEPS)
    assert (config.warmup_config().num_envs, config.warmup_config().ppo.num_minibatches) == (WARMUP_ENVS, 1)
    trainer = loop.precompile(loop.make_trainer(config, fake_env()))
    seen = []
    for progress in loop.run(trainer, loop.fresh_start(trainer)):
        params = loop.host_copy(progress.state.params)
        seen.append((progress.iteration, progress.env_steps, jax.tree.leaves(progress.env_state)[0].shape[0], params))
    assert [s[:3] for s in seen] == [(1, WARMUP_ENVS * UNROLL, WARMUP_ENVS, ), (2, WARMUP_STEPS, WARMUP_ENVS),
                                     (3, WARMUP_STEPS + STEPS, NUM_ENVS), (4, WARMUP_STEPS + 2 * STEPS, NUM_ENVS)]
    assert trainer.compiled.done() and trainer.compiled.exception() is None
    assert not leaves_equal(seen[1][3], seen[2][3])  # the num_envs phase learns on from the warmup's state


def test_after_a_warmup_the_num_envs_compile_waits_for_its_gate(monkeypatch):
    """precompile(gate=...): the num_envs iteration is not traced until the gate is set (by
    `python -m train` once the walk check compiled); `run` sets it at the switch to num_envs."""
    lowered = []
    real_lower = loop._lower
    monkeypatch.setattr(loop, "_lower", lambda t: (lowered.append(t.config.num_envs), real_lower(t))[1])
    config = small_config(num_timesteps=WARMUP_STEPS + STEPS, warmup_envs=WARMUP_ENVS, warmup_steps=WARMUP_STEPS)
    gate = threading.Event()
    trainer = loop.precompile(loop.make_trainer(config, fake_env()), gate=gate)
    try:
        trainer.warmup.compiled.result()
        time.sleep(0.5)  # the background thread would have traced num_envs by now without the gate
        assert lowered == [WARMUP_ENVS] and not trainer.compiled.done() and trainer.gate is gate
        waiting = [t for t in threading.enumerate() if t.name == "iteration-compile-gate"]
        assert waiting and all(t.daemon for t in waiting)  # a run that ends inside its warmup exits
    finally:
        gate.set()  # a failed assert above must not leave the compile waiting
    envs_seen = [jax.tree.leaves(p.env_state)[0].shape[0] for p in loop.run(trainer, loop.fresh_start(trainer))]
    assert envs_seen == [WARMUP_ENVS, WARMUP_ENVS, NUM_ENVS] and gate.is_set()
    assert lowered == [WARMUP_ENVS, NUM_ENVS] and trainer.compiled.exception() is None


def test_after_a_warmup_the_switch_to_num_envs_compiles_neither_reset_nor_iteration():
    """The background job after a warmup compiles the num_envs reset and iteration from abstract
    arguments that match `run`'s, so neither compiles at the switch (the compile count would
    miss a disk hit: the persistent cache is off)."""
    compiled_names, on = [], {"on": False}

    def listener(name, secs, **kwargs):
        if on["on"] and name == "/jax/core/compile/backend_compile_duration":
            compiled_names.append(str(kwargs.get("fun_name", "")))

    config = small_config(num_timesteps=WARMUP_STEPS + STEPS, warmup_envs=WARMUP_ENVS, warmup_steps=WARMUP_STEPS)
    jax.monitoring.register_event_duration_secs_listener(listener)
    cache = jax.config.jax_enable_compilation_cache
    jax.config.update("jax_enable_compilation_cache", False)
    try:
        trainer = loop.precompile(loop.make_trainer(config, fake_env()))
        trainer.compiled.result()
        for progress in loop.run(trainer, loop.fresh_start(trainer)):
            on["on"] = progress.env_steps == WARMUP_STEPS  # from the warmup's last iteration to num_envs' first
    finally:
        jax.config.update("jax_enable_compilation_cache", cache)
        jax.monitoring.unregister_event_duration_listener(listener)
    assert progress.env_steps == WARMUP_STEPS + STEPS
    assert not [n for n in compiled_names if "reset" in n or "iteration" in n], compiled_names


def test_cli_warmup_resumes_inside_and_past_it(tmp_path, monkeypatch):
    out = tmp_path / "run"
    warmup = ["--warmup-envs", str(WARMUP_ENVS), "--warmup-steps", str(WARMUP_STEPS)]
    root = out / checkpoint_io.CHECKPOINTS_SUBDIR
    # Stopped by the time limit after the first warmup iteration, then resumed to the end.
    args = cli_args(out, 2, *warmup)
    args[args.index("--num-timesteps") + 1] = str(WARMUP_STEPS + 2 * STEPS)
    assert cli.main([*args, "--time-limit-s", "1e-9"], env=fake_env()) == 0
    assert checkpoint_io.restore(root)[1]["env_steps"] == WARMUP_ENVS * UNROLL
    starts = _spy_on_starts(monkeypatch)
    assert cli.main([*args, "--resume"], env=fake_env()) == 0
    _, meta = checkpoint_io.restore(root)
    assert (meta["iteration"], meta["env_steps"]) == (4, WARMUP_STEPS + 2 * STEPS)
    assert sorted(checkpoint_io.step_folders(root))[-3:] == [2, 3, 4]
    # Past the warmup a resume runs num_envs only: one more iteration of STEPS env steps.
    args[args.index("--num-timesteps") + 1] = str(WARMUP_STEPS + 3 * STEPS)
    assert cli.main([*args, "--resume"], env=fake_env()) == 0
    assert checkpoint_io.restore(root)[1]["env_steps"] == WARMUP_STEPS + 3 * STEPS
    assert [s[:2] for s in starts] == [(1, WARMUP_ENVS * UNROLL), (4, WARMUP_STEPS + 2 * STEPS)]
