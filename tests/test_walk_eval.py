"""The walking check during training (train/evaluate.py) and the learning-curve plot (train/curves.py)."""

import dataclasses
import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train import curves, evaluate, loop
from train.config import ConfigError, PPOConfig, TrainConfig


@pytest.fixture(scope="module")
def walk_trainer():
    config = TrainConfig(num_envs=2, num_timesteps=8, num_eval_envs=2, output_dir="unused",
                         ppo=PPOConfig(unroll_length=4, num_minibatches=2))
    trainer = loop.make_trainer(config)
    return trainer, trainer.init(jax.random.PRNGKey(0))


@pytest.fixture(scope="module")
def walk_out(walk_trainer):
    trainer, state = walk_trainer
    walker = evaluate.make_walk_evaluator(trainer, seconds=0.12, settle_s=0.04)  # 6 steps, 4 averaged
    return walker, evaluate.walk(walker, state, jax.random.PRNGKey(1))


class _Compiles:
    """Counts XLA backend compiles (jax.monitoring events) while `on`."""

    def __init__(self):
        self.on, self.count = False, 0

    def _event(self, name, secs, **kwargs):
        self.count += self.on and name == "/jax/core/compile/backend_compile_duration"

    def during(self, fn, *args):
        self.on, before = True, self.count
        try:
            return fn(*args), self.count - before
        finally:
            self.on = False


@pytest.fixture(scope="module")
def compiles():
    counter = _Compiles()
    jax.monitoring.register_event_duration_secs_listener(counter._event)
    yield counter
    jax.monitoring.unregister_event_duration_listener(counter._event)


def test_a_precompiled_walk_check_compiles_nothing_and_matches(walk_trainer, walk_out, compiles):
    trainer, state = walk_trainer
    fresh = evaluate.make_walk_evaluator(trainer, seconds=0.12, settle_s=0.04)
    pre = evaluate.precompile(fresh, state)
    assert pre.compiled is not None and fresh.compiled is None
    pre.compiled.result()
    out, n = compiles.during(evaluate.walk, pre, state, jax.random.PRNGKey(1))
    assert n == 0  # the jitted run found the background executable
    assert out == pytest.approx(walk_out[1])
    other = evaluate.make_walk_evaluator(trainer, seconds=0.12, settle_s=0.04)
    _, n = compiles.during(evaluate.walk, other, state, jax.random.PRNGKey(1))
    assert n == 1  # without it, the check compiles (what the count would miss)
    # a check called while the background compile still runs waits for it: one compile in all
    third = evaluate.make_walk_evaluator(trainer, seconds=0.12, settle_s=0.04)
    out, n = compiles.during(lambda: evaluate.walk(evaluate.precompile(third, state), state, jax.random.PRNGKey(1)))
    assert n == 1 and out == pytest.approx(walk_out[1])


def test_the_iterations_background_compile_sees_the_a1_envs_state_as_the_loop_makes_it(walk_trainer):
    """loop.precompile's abstract env state matches the real reset's leaf for leaf: shape, dtype,
    sharding and weak type (the A1 env's per-robot gains are weak floats; a spec without them made
    the first iteration compile a second time)."""
    from rl2ac_jax import sharding

    trainer, state = walk_trainer
    placed = sharding.place(state)
    real = trainer.reset(jax.random.split(jax.random.split(placed.key)[1], trainer.config.num_envs))
    spec = loop.abstract_env_state(trainer)
    got = [(x.shape, x.dtype, x.weak_type, x.sharding) for x in jax.tree.leaves(spec)]
    want = [(x.shape, x.dtype, x.weak_type, x.sharding) for x in jax.tree.leaves(real)]
    assert got == want and any(w for _, _, w, _ in want)


def test_the_a1_training_programs_are_the_same_for_every_seed(walk_trainer):
    """The per-slot Table II model goes into the iteration and the reset as arguments, not as
    constants: another seed randomizes other robots but lowers to the same programs, so a run with
    it finds the first one's executables in the compilation cache."""
    trainer, _ = walk_trainer
    other = loop.make_trainer(dataclasses.replace(trainer.config, seed=1))
    fields, others = trainer.iteration.fields, other.iteration.fields
    assert {"body_mass", "geom_friction"} <= set(fields) and fields.keys() == trainer.reset.fields.keys()
    assert all(v.shape[0] == trainer.config.num_envs for v in fields.values())
    assert not np.allclose(fields["geom_friction"], others["geom_friction"])  # other robots
    assert loop._lower_reset(trainer).as_text() == loop._lower_reset(other).as_text()
    assert loop._lower(trainer).as_text() == loop._lower(other).as_text()


def test_a_failed_background_compile_is_reported_once_and_the_check_still_runs(walk_out, walk_trainer, capsys, monkeypatch):
    import concurrent.futures

    walker, expected = walk_out
    failed = concurrent.futures.Future()
    failed.set_exception(RuntimeError("out of memory while autotuning"))
    monkeypatch.setattr(evaluate, "_warned", [])
    broken = dataclasses.replace(walker, compiled=failed)
    state = walk_trainer[1]
    assert evaluate.walk(broken, state, jax.random.PRNGKey(1)) == pytest.approx(expected)
    assert evaluate.walk(broken, state, jax.random.PRNGKey(1)) == pytest.approx(expected)
    err = capsys.readouterr().err
    assert err.count("background compile failed") == 1 and "out of memory while autotuning" in err


def test_train_compiles_the_walk_check_while_it_trains(tmp_path, monkeypatch, compiles):
    from fake_env import FakeA1Env
    from train import __main__ as cli

    names = [name for name, _ in evaluate.WALK_COMMANDS]

    def run(params, normalizer, key):  # a stand-in check: the fake env has no fixed commands
        s = sum(jnp.sum(x) for x in jax.tree.leaves(params)) * 0.0 + jax.random.uniform(key)
        return {f"walk/{n}/{m}": s for n in names for m in ("vx", "vy", "yaw_rate", "fall")}

    monkeypatch.setattr(evaluate, "make_walk_evaluator", lambda trainer: evaluate.WalkEvaluator(jax.jit(run), 1, 1))
    checks, real_walk = [], evaluate.walk

    def spy(walker, state, key):  # waits for the background compile, then counts the check's own
        done = walker.compiled is not None and walker.compiled.result() is not None
        out, n = compiles.during(real_walk, walker, state, key)
        checks.append((done, n))
        return out

    monkeypatch.setattr(evaluate, "walk", spy)
    real_precompile = evaluate.precompile

    def precompile_and_wait(walker, state):  # done before the first check falls due
        walker = real_precompile(walker, state)
        walker.compiled.result()
        return walker

    monkeypatch.setattr(evaluate, "precompile", precompile_and_wait)
    args = ["--num-envs", "4", "--ppo.unroll-length", "4", "--ppo.num-minibatches", "2",
            "--ppo.num-epochs", "1", "--episode-length", "6", "--num-timesteps", str(3 * 16),
            "--output-dir", str(tmp_path / "run"), "--eval-interval", "2", "--log-interval", "1"]
    assert cli.main(args, env=FakeA1Env(episode_length=6)) == 0
    assert checks == [(True, 0), (True, 0)]  # iterations 2 and 3 (the last), both precompiled
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [("walk/vx05/vx" in r) for r in rows] == [False, True, True]


def test_a_check_due_while_its_program_compiles_is_skipped_and_the_last_one_waits(tmp_path, monkeypatch, capsys):
    """Training does not stop for the walking check's background compile: checks that fall due
    before it is done are skipped (and say so); the last check of the run waits for it."""
    import concurrent.futures

    from fake_env import FakeA1Env
    from train import __main__ as cli

    names = [name for name, _ in evaluate.WALK_COMMANDS]

    def run(params, normalizer, key):
        s = sum(jnp.sum(x) for x in jax.tree.leaves(params)) * 0.0 + jax.random.uniform(key)
        return {f"walk/{n}/{m}": s for n in names for m in ("vx", "vy", "yaw_rate", "fall")}

    pending = concurrent.futures.Future()  # a compile that finishes only when the last check runs
    monkeypatch.setattr(evaluate, "make_walk_evaluator", lambda trainer: evaluate.WalkEvaluator(jax.jit(run), 1, 1))
    monkeypatch.setattr(evaluate, "precompile", lambda walker, state: dataclasses.replace(walker, compiled=pending))
    real_walk, checked = evaluate.walk, []

    def last_check(walker, state, key):
        checked.append(evaluate.ready(walker))
        pending.set_result(None)
        return real_walk(walker, state, key)

    monkeypatch.setattr(evaluate, "walk", last_check)
    args = ["--num-envs", "4", "--ppo.unroll-length", "4", "--ppo.num-minibatches", "2",
            "--ppo.num-epochs", "1", "--episode-length", "6", "--num-timesteps", str(3 * 16),
            "--output-dir", str(tmp_path / "run"), "--eval-interval", "1", "--log-interval", "1"]
    assert cli.main(args, env=FakeA1Env(episode_length=6)) == 0
    assert checked == [False]  # one check, the last, called while the compile was pending
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [("walk/vx05/vx" in r) for r in rows] == [False, False, True]
    out = capsys.readouterr().out
    assert out.count("walking check skipped, its program is still compiling") == 2
    assert "first iteration after" in out and "envs reset and iteration compile" in out


def test_after_a_warmup_the_walk_check_compiles_before_the_num_envs_iteration(tmp_path, monkeypatch):
    """--warmup-envs with checks: the num_envs iteration is traced only once the walk check's
    background compile is done (the check falls due within eval_interval iterations, num_envs
    only after warmup_steps), not beside it."""
    import concurrent.futures

    from fake_env import FakeA1Env
    from train import __main__ as cli

    names = [name for name, _ in evaluate.WALK_COMMANDS]

    def run(params, normalizer, key):
        s = sum(jnp.sum(x) for x in jax.tree.leaves(params)) * 0.0 + jax.random.uniform(key)
        return {f"walk/{n}/{m}": s for n in names for m in ("vx", "vy", "yaw_rate", "fall")}

    events, real_lower = [], loop._lower

    def walk_precompile(walker, state):  # the check's compile, done at once
        events.append("walk check compiled")
        done = concurrent.futures.Future()
        done.set_result(None)
        return dataclasses.replace(walker, compiled=done)

    monkeypatch.setattr(evaluate, "make_walk_evaluator", lambda trainer: evaluate.WalkEvaluator(jax.jit(run), 1, 1))
    monkeypatch.setattr(evaluate, "precompile", walk_precompile)
    monkeypatch.setattr(loop, "_lower", lambda t: (events.append(f"{t.config.num_envs} envs traced"), real_lower(t))[1])
    args = ["--num-envs", "4", "--ppo.unroll-length", "4", "--ppo.num-minibatches", "2",
            "--ppo.num-epochs", "1", "--episode-length", "6", "--num-timesteps", str(2 * 8 + 16),
            "--warmup-envs", "2", "--warmup-steps", str(2 * 8), "--warmup-minibatches", "1",
            "--output-dir", str(tmp_path / "run"), "--eval-interval", "1", "--log-interval", "1"]
    assert cli.main(args, env=FakeA1Env(episode_length=6)) == 0
    assert events == ["2 envs traced", "walk check compiled", "4 envs traced"]


def _crafted_checks(monkeypatch, walking_from: int):
    """The walk check stands in (the fake env has no fixed commands): iteration i's check walks
    (meets the nominal criteria) from iteration `walking_from` on, and stands still before."""
    import concurrent.futures

    names = [name for name, _ in evaluate.WALK_COMMANDS]

    def run(params, normalizer, key):
        s = sum(jnp.sum(x) for x in jax.tree.leaves(params)) * 0.0
        return {f"walk/{n}/{m}": s for n in names for m in ("vx", "vy", "yaw_rate", "fall")}

    def walk(walker, state, key):
        on = float(int(key[-1]) >= walking_from)  # key: PRNGKey(iteration)
        out = {f"walk/{n}/{m}": 0.0 for n in names for m in ("vx", "vy", "yaw_rate", "fall")}
        out.update({"walk/vx05/vx": 0.5 * on, "walk/vx02/vx": 0.2 * on, "walk/yaw05/yaw_rate": 0.5 * on})
        return out

    def precompiled(walker, state):  # ready at once: no check is skipped
        done = concurrent.futures.Future()
        done.set_result(None)
        return dataclasses.replace(walker, compiled=done)

    monkeypatch.setattr(evaluate, "make_walk_evaluator", lambda trainer: evaluate.WalkEvaluator(jax.jit(run), 1, 1))
    monkeypatch.setattr(evaluate, "precompile", precompiled)
    monkeypatch.setattr(evaluate, "walk", walk)


def test_snapshot_first_walk_keeps_the_policy_of_the_first_passing_check_once(tmp_path, monkeypatch, capsys):
    from eval.walk import passes_in_training
    from fake_env import FakeA1Env
    from rl2ac_jax import checkpoint_io
    from train import __main__ as cli
    from train import checkpoint

    _crafted_checks(monkeypatch, walking_from=2)
    out = tmp_path / "run"
    args = ["--num-envs", "4", "--ppo.unroll-length", "4", "--ppo.num-minibatches", "2",
            "--ppo.num-epochs", "1", "--episode-length", "6", "--num-timesteps", str(3 * 16),
            "--output-dir", str(out), "--eval-interval", "1", "--log-interval", "1",
            "--checkpoint-interval", "100", "--snapshot-first-walk"]
    assert cli.main(args, env=FakeA1Env(episode_length=6)) == 0
    kept = checkpoint_io.step_folders(checkpoint.first_walk_dir(out) / checkpoint_io.CHECKPOINTS_SUBDIR)
    assert list(kept) == [2]  # iteration 2's check walked first; 3's walked too, but later
    tree, meta = checkpoint_io.restore(checkpoint.first_walk_dir(out))
    assert (meta["iteration"], meta["env_steps"]) == (2, 2 * 16) and set(tree["params"]) == {"cenet", "actor"}
    assert "first walk at iteration 2 (32 env steps" in capsys.readouterr().out
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [passes_in_training(r) for r in rows] == [False, True, True]
    # A resume whose checks walk from the start keeps the first one.
    _crafted_checks(monkeypatch, walking_from=0)
    args[args.index("--num-timesteps") + 1] = str(4 * 16)
    assert cli.main([*args, "--resume"], env=FakeA1Env(episode_length=6)) == 0
    assert list(checkpoint_io.step_folders(checkpoint.first_walk_dir(out) / checkpoint_io.CHECKPOINTS_SUBDIR)) == [2]
    # Without the flag, or with checks that never walk, nothing is kept.
    _crafted_checks(monkeypatch, walking_from=10**6)
    assert cli.main([*args[:-1], "--output-dir", str(tmp_path / "never"), "--snapshot-first-walk"],
                    env=FakeA1Env(episode_length=6)) == 0
    _crafted_checks(monkeypatch, walking_from=0)
    assert cli.main([*args[:-1], "--output-dir", str(tmp_path / "off")], env=FakeA1Env(episode_length=6)) == 0
    assert not checkpoint.first_walk_dir(tmp_path / "never").exists()
    assert not checkpoint.first_walk_dir(tmp_path / "off").exists()
    # A fresh run into a folder whose first_walk/ is another run's says so and starts nothing.
    shutil.rmtree(out / checkpoint_io.CHECKPOINTS_SUBDIR)
    capsys.readouterr()
    assert cli.main(args, env=FakeA1Env(episode_length=6)) == 2
    assert "first_walk is another run's: pass another --output-dir" in capsys.readouterr().err


def test_snapshot_first_walk_needs_walk_checks():
    with pytest.raises(ConfigError, match="needs walk checks: pass --eval-interval"):
        TrainConfig(eval_interval=0, snapshot_first_walk=True)


def test_walk_check_reports_every_command(walk_out):
    walker, out = walk_out
    assert walker.num_envs == 2 and walker.steps == 6
    names = [name for name, _ in evaluate.WALK_COMMANDS]
    assert set(out) == {f"walk/{n}/{m}" for n in names for m in ("vx", "vy", "yaw_rate", "fall")}
    for name in names:
        assert 0.0 <= out[f"walk/{name}/fall"] <= 1.0
        assert np.isfinite(out[f"walk/{name}/vx"])
    # An untrained policy does not walk at 0.5 m/s in 0.12 s.
    assert abs(out["walk/vx05/vx"]) < 0.3


def test_no_walk_check_for_envs_without_fixed_commands():
    from fake_env import FakeA1Env

    config = TrainConfig(env_name="fake", num_envs=4, num_timesteps=16, episode_length=6,
                         output_dir="unused", ppo=PPOConfig(unroll_length=4, num_minibatches=2))
    assert evaluate.make_walk_evaluator(loop.make_trainer(config, FakeA1Env(episode_length=6))) is None


def test_curves_plot_and_resume_rows(tmp_path):
    rows = [{"iteration": 10, "env_steps": 1000, "episode/reward": 1.0},
            {"iteration": 20, "env_steps": 2000, "episode/reward": 2.0, "walk/vx05/vx": 0.1, "walk/vx05/fall": 0.5},
            {"iteration": 20, "env_steps": 2000, "episode/reward": 3.0, "walk/vx05/vx": 0.2, "walk/vx05/fall": 0.4}]
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    got = curves.read_rows(tmp_path)
    assert [r["episode/reward"] for r in got] == [1.0, 3.0]  # a resumed run's later row wins
    # a metrics file named directly, plain or gzipped (as kept under benchmarks/results/)
    import gzip

    (tmp_path / "kept.jsonl.gz").write_bytes(gzip.compress((tmp_path / "metrics.jsonl").read_bytes()))
    assert curves.read_rows(tmp_path / "kept.jsonl.gz") == got == curves.read_rows(tmp_path / "metrics.jsonl")
    kept = tmp_path / "kept"
    kept.mkdir()
    (tmp_path / "kept.jsonl.gz").rename(kept / "run.jsonl.gz")
    assert curves.main([str(kept / "run.jsonl.gz")]) == 0 and (kept / "learning_curve.png").stat().st_size > 1000
    assert curves.main([str(tmp_path)]) == 0
    assert (tmp_path / "learning_curve.png").stat().st_size > 1000
    assert curves.main([str(tmp_path / "nothing")]) == 2
    assert curves.TERRAIN_PANEL not in curves.panels_of(got)  # a flat run: no level panel
    got[-1]["terrain/level"] = 4.5
    assert curves.panels_of(got)[-1] == curves.TERRAIN_PANEL


def test_curves_leave_out_the_episodes_cut_short_by_a_resume():
    """A resume resets the envs: the episode figures dip until the robots run a full episode again
    (elapsed_s, seconds since each run began, drops at a resume); the walk checks stay."""
    def row(it, elapsed, length, reward):
        return {"iteration": it, "env_steps": 100 * it, "elapsed_s": elapsed, "episode/length": length,
                "episode/reward": reward, "walk/vx05/vx": 0.5}

    rows = [row(1, 10.0, 990.0, 24.0), row(2, 20.0, 995.0, 25.0),  # the first run
            row(3, 5.0, 80.0, 2.0), row(4, 8.0, 600.0, 15.0),  # resumed: cut-short episodes
            row(5, 11.0, 990.0, 24.5), row(6, 14.0, 100.0, 3.0)]  # back to full; a real dip later stays
    got = curves.after_resumes(rows)
    assert [r.get("episode/reward") for r in got] == [24.0, 25.0, None, None, 24.5, 3.0]
    assert all(r["walk/vx05/vx"] == 0.5 for r in got) and rows[2]["episode/reward"] == 2.0  # input kept
    # a policy that got worse after the resume shows again after MAX_MASKED_ROWS rows
    worse = rows[:2] + [row(3 + i, 5.0 + i, 100.0, 3.0) for i in range(curves.MAX_MASKED_ROWS + 2)]
    shown = [r.get("episode/reward") for r in curves.after_resumes(worse)[2:]]
    assert shown == [None] * curves.MAX_MASKED_ROWS + [3.0, 3.0]
    # rows without elapsed_s (no resume to see) and the very start of a run are kept as logged
    assert curves.after_resumes([{k: v for k, v in r.items() if k != "elapsed_s"} for r in rows])[2]["episode/reward"] == 2.0
    assert curves.after_resumes([row(1, 10.0, 50.0, 1.0)])[0]["episode/reward"] == 1.0


def test_walk_figures_of_a_batch_of_conditions_by_hand():
    """eval.walk runs its nominal conditions as one batch, n robots each: each condition's figures
    come from its own n robots, over the steps after the settle while a robot is up."""
    from types import SimpleNamespace

    from eval import walk

    T, B = 4, 4  # conditions "a" (robots 0, 1) and "b" (robots 2, 3)
    t, b = np.meshgrid(np.arange(T), np.arange(B), indexing="ij")
    alive = np.ones((T, B))
    alive[2:, 1] = 0.0  # robot 1 is down from step 2 on
    v_body = np.zeros((T, B, 3))
    v_body[..., 0], v_body[..., 1] = 10.0 * b + t, 1.0
    rec = SimpleNamespace(alive=alive, v_body=v_body, w_z=-(10.0 * b + t))
    got = walk.summarize(rec, ["a", "b"], n=2, settle=1)
    # robot 0: steps 1-3 (mean 2), robot 1: step 1 only (11); robots 2, 3: 22 and 32
    assert got["a"] == dict(vx=6.5, vy=1.0, yaw_rate=-6.5, fall_rate=0.5)
    assert got["b"] == dict(vx=27.0, vy=1.0, yaw_rate=-27.0, fall_rate=0.0)


def test_curves_of_two_runs_share_panels_and_a_table_at_the_same_env_steps(tmp_path):
    def run(name, vx, steps):
        d = tmp_path / name
        d.mkdir()
        rows = [{"iteration": i, "env_steps": s, "wall_time_s": 10.0 * i, "episode/reward": float(i),
                 "walk/vx05/vx": v, "walk/vx05/fall": 0.0} for i, (s, v) in enumerate(zip(steps, vx), 1)]
        (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        return str(d)

    old = run("old", [0.1, 0.3, 0.45], [25e6, 50e6, 100e6])
    new = run("new", [0.2, 0.48], [50e6, 100e6])  # logs less often, starts later
    png = tmp_path / "cmp.png"
    assert curves.main([old, new, "--labels", "4096", "16384", "--out", str(png), "--at-steps", "25", "100"]) == 0
    assert png.stat().st_size > 1000
    table = (tmp_path / "cmp.md").read_text().splitlines()
    assert table[0].startswith("| env steps | run | vx at cmd 0.5 |")
    body = table[2:]
    # 25M: the new run has nothing logged that early, so it has no row; 100M: both, each its own value
    assert [r.split(" | ")[1] for r in body] == ["4096", "4096", "16384"]
    assert body[1].split(" | ")[2] == "0.450" and body[2].split(" | ")[2] == "0.480"
    # a check logged earlier than the asked steps says where it is from
    assert curves.main([old, new, "--labels", "a", "b", "--out", str(png), "--at-steps", "75"]) == 0
    row_a = (tmp_path / "cmp.md").read_text().splitlines()[2].split(" | ")
    assert row_a[1] == "a" and row_a[2] == "0.300 (at 50M)"
    assert curves.main([old, new, "--labels", "one"]) == 2  # one label for two runs
    assert curves.main([old, new, "--labels", "x", "x"]) == 2  # two runs under one label
    assert curves.main([old, "--at-steps", "x", new]) == 2
    assert curves.main([old, "--bogus"]) == 2
