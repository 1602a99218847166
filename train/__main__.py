"""`python -m train`: train the RL2AC policy (PPO + CENet) on a brax env.

    python -m train --num-envs 4096 --output-dir runs/a1 --ppo.learning-rate 1e-3
    python -m train --output-dir runs/a1 --resume            # continue from the newest checkpoint

Writes <output-dir>/config.json, checkpoints/<iteration>/ and tensorboard/. Bad arguments,
an unusable checkpoint or env contract violations end with one `error: ...` line and exit 2.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import io
import json
import pathlib
import re
import shlex
import sys
import threading
import time
from typing import Optional, Sequence

import jax
import numpy as np
import tqdm
import tyro
from brax import envs
from tensorboardX import SummaryWriter

from eval import walk as walk_lib
from rl2ac_jax import compile_cache
from train import checkpoint, curriculum_state, environment, evaluate, loop
from train.checkpoint import CheckpointError
from train.config import COMMANDS_FILE, ConfigError, TrainConfig

PROG = "python -m train"
TENSORBOARD_SUBDIR = "tensorboard"
_BOX = re.compile(r"[│╭╮╰╯─┃━┏┓┗┛]+")


class UsageError(ConfigError):
    """A bad command line; the message is one line."""


def parse_args(argv: Optional[Sequence[str]]) -> TrainConfig:
    """tyro over TrainConfig; its boxed error message is turned into one line."""
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            return tyro.cli(TrainConfig, args=argv, prog=PROG)
    except SystemExit as e:
        if e.code in (0, None):  # --help
            raise
        raise UsageError(_first_message(captured.getvalue())) from None


def _first_message(text: str) -> str:
    """The text of the first box section of a tyro error, on one line."""
    lines = [_BOX.sub(" ", line).strip() for line in text.splitlines()]
    body: list[str] = []
    for line in lines[1:]:  # lines[0] is the box title
        if not line:
            if body:
                break
            continue
        body.append(line)
    message = " ".join(body) or (lines[0] if lines else "") or "invalid arguments"
    return f"{message} (see {PROG} --help)"


def q_default_of(env: envs.Env) -> Optional[list[float]]:
    """The env's default joint angles [12] (attribute `q_default`), when it has them."""
    q_default = getattr(env.unwrapped, "q_default", None)
    return None if q_default is None else np.asarray(q_default, dtype=float).ravel().tolist()


def check_start(config: TrainConfig) -> None:
    """The start's one-line errors, before anything is traced: --resume without a checkpoint, a
    fresh run into a folder that holds one."""
    root = checkpoint.checkpoint_root(config.output_dir)
    if config.resume:
        checkpoint.checkpoint_io.find_checkpoint(root)
    elif checkpoint.checkpoint_io.step_folders(root):
        raise UsageError(f"{root} already holds checkpoints: pass --resume or another --output-dir")
    elif config.snapshot_first_walk and (kept := checkpoint.first_walk_dir(config.output_dir)).exists():
        raise UsageError(f"{kept} is another run's: pass another --output-dir or remove it")
    if config.init_from:
        checkpoint.checkpoint_io.find_checkpoint(config.init_from)


def prepare_start(trainer: loop.Trainer) -> tuple[loop.Start, float]:
    """(Start, wall seconds already spent) for a fresh run or for --resume."""
    config = trainer.config
    root = checkpoint.checkpoint_root(config.output_dir)
    check_start(config)  # fail before building the target
    if config.resume:
        start, meta = checkpoint.restore(root, loop.abstract_state(trainer))
        tiles, note = curriculum_state.restore_tiles(
            meta.get(curriculum_state.META_KEY), curriculum_state.grid_of(trainer.base_env),
            config.num_envs, seed=config.seed + start.iteration)
        if note:
            print(note, flush=True)
        return dataclasses.replace(start, env_tiles=tiles), float(meta.get("wall_time_s", 0.0))
    if config.init_from:  # warm start: the other run's state, this run's counters from 0
        start, _ = checkpoint.restore(config.init_from, loop.abstract_state(trainer))
        return loop.Start(state=start.state), 0.0
    return loop.fresh_start(trainer), 0.0


METRICS_FILE = "metrics.jsonl"  # one JSON line per logged iteration (learning curves, plots);
# wall_time_s: iteration seconds of the whole chain; elapsed_s: seconds since this run began training
_clock = time.monotonic  # the time limit's clock (a test replaces it)


def _log(writer: SummaryWriter, metrics: dict[str, float], env_steps: int,
         jsonl: Optional[pathlib.Path] = None, **extra: float) -> None:
    for name, value in metrics.items():
        writer.add_scalar(name, value, env_steps)
    if jsonl is not None:
        row = {"env_steps": env_steps, **extra, **{k: float(v) for k, v in metrics.items()}}
        with jsonl.open("a") as f:
            f.write(json.dumps(row) + "\n")


def setup(
    config: TrainConfig,
    env: Optional[envs.Env] = None,
    wrap_fn: Optional[environment.WrapFn] = None,
) -> tuple[loop.Trainer, loop.Start, float]:
    """Trainer, Start and wall seconds spent so far; raises ConfigError/CheckpointError."""
    trainer = loop.make_trainer(config, env, wrap_fn)
    check_start(config)  # a bad start fails here, before a compile it would have to wait for
    # After a warmup the walk check's program compiles before the num_envs iteration (`train`)
    gate = threading.Event() if config.warmup_envs and config.eval_interval else None
    if config.resume or config.init_from:  # restoring is quick and may fail: before the compile
        start, wall_time = prepare_start(trainer)
        if start.env_steps < config.num_timesteps:  # a finished run has nothing to compile for
            trainer = loop.precompile(trainer, start.env_steps, gate)  # compiles while the envs reset
    else:
        trainer = loop.precompile(trainer, gate=gate)  # compiles while the state is initialised and the envs reset
        start, wall_time = prepare_start(trainer)
    return trainer, start, wall_time


def train(trainer: loop.Trainer, start: loop.Start, wall_time: float = 0.0,
          setup_s: Optional[float] = None) -> loop.Progress | None:
    """Runs training with progress bar, TensorBoard and checkpoints; returns the last Progress.

    A walking check that falls due while its program is still compiling in the background is
    skipped (the next one runs), so training does not stop for that compile; the last check
    waits for it. `setup_s`, the seconds `setup` took, goes into the start-up line printed after
    the first iteration.
    """
    config = trainer.config
    output_dir = pathlib.Path(config.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    record = config.to_dict()
    env_config = getattr(trainer.base_env.unwrapped, "config", None)
    if dataclasses.is_dataclass(env_config):  # the env's every setting (reward weights too)
        record["env_config"] = dataclasses.asdict(env_config)
    (output_dir / "config.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
    q_default = q_default_of(trainer.base_env)
    grid = curriculum_state.grid_of(trainer.base_env)  # the tiles go into each checkpoint
    evaluator = walker = None
    if config.eval_interval:
        walker = evaluate.make_walk_evaluator(trainer)  # fixed commands, nominal robots
        if walker is None:  # an env without fixed commands: brax's Evaluator
            evaluator = evaluate.make_evaluator(trainer, start.state.key)

    last, reward, env_steps = None, float("nan"), start.env_steps
    first_walk_kept = not config.snapshot_first_walk or checkpoint.has_first_walk(output_dir)
    bar = tqdm.tqdm(
        total=config.num_iterations * config.steps_per_iteration,
        initial=start.env_steps,
        unit="step",
        unit_scale=True,
        dynamic_ncols=True,
    )
    with SummaryWriter(str(output_dir / TENSORBOARD_SUBDIR)) as writer, \
            checkpoint.Checkpointer(output_dir, config.keep_checkpoints) as checkpointer, bar:
        run_start = _clock()  # the limit counts compile, evals and checkpoints, not only iterations
        for progress in loop.run(trainer, start):
            if last is None:
                tqdm.tqdm.write(_startup_line(setup_s, _clock() - run_start, progress.seconds))
            last, metrics = progress, dict(progress.metrics)
            wall_time += progress.seconds
            steps, env_steps = progress.env_steps - env_steps, progress.env_steps  # a warmup's are fewer
            steps_per_s = steps / max(progress.seconds, 1e-9)
            metrics["perf/steps_per_s"] = steps_per_s
            if metrics["episode/count"] > 0:
                reward = metrics["episode/reward"]
            bar.update(steps)
            bar.set_postfix(reward=f"{reward:.3g}", sps=f"{steps_per_s:.3g}", refresh=False)

            if walker is not None and walker.compiled is None:  # compiles while training runs
                walker = evaluate.precompile(walker, progress.state)
                if trainer.gate is not None:  # then a warmup's num_envs iteration
                    walker.compiled.add_done_callback(lambda _: trainer.gate.set())
            elif walker is None and trainer.gate is not None:
                trainer.gate.set()
            out_of_time = 0 < config.time_limit_s <= _clock() - run_start
            done = progress.env_steps >= config.num_timesteps or out_of_time
            due = config.eval_interval and (progress.iteration % config.eval_interval == 0 or done)
            if due and walker is not None and not done and not evaluate.ready(walker):
                tqdm.tqdm.write(f"it {progress.iteration}: walking check skipped, its program is still compiling")
                due = False
            walked = False  # this check is the run's first to meet the nominal walking criteria
            if due:
                if walker is not None:
                    walk = evaluate.walk(walker, progress.state, jax.random.PRNGKey(progress.iteration))
                    metrics.update(walk)
                    tqdm.tqdm.write(_walk_line(progress, walk, wall_time))
                    walked = not first_walk_kept and walk_lib.passes_in_training(walk)
                else:
                    metrics.update(evaluate.evaluate(evaluator, progress.state))
            if progress.iteration % config.log_interval == 0 or done:
                _log(writer, metrics, progress.env_steps, output_dir / METRICS_FILE,
                     iteration=progress.iteration, wall_time_s=round(wall_time, 2),
                     elapsed_s=round(_clock() - run_start, 2))
            crossed = snapshots_crossed(config, progress.env_steps, steps)
            if progress.iteration % config.checkpoint_interval == 0 or done or crossed or walked:
                meta = checkpoint.make_meta(
                    trainer, progress.iteration, progress.env_steps, wall_time, q_default
                )
                if grid is not None and progress.env_state is not None:
                    meta[curriculum_state.META_KEY] = curriculum_state.snapshot(grid, progress.env_state)
                step_dir = checkpointer.save(progress.iteration, progress.state, meta)
                if crossed:
                    snap = checkpoint.write_snapshot(step_dir, output_dir, progress.env_steps)
                    tqdm.tqdm.write(f"snapshot of iteration {progress.iteration} "
                                    f"({progress.env_steps} env steps): {snap}")
                if walked:
                    first_walk_kept = True
                    snap = checkpoint.write_first_walk(step_dir, output_dir)
                    tqdm.tqdm.write(f"first walk at iteration {progress.iteration} ({progress.env_steps} env "
                                    f"steps, {_clock() - run_start:.0f} s of this run): its policy is {snap}")
            if out_of_time:
                tqdm.tqdm.write(f"time limit {config.time_limit_s:g} s reached at iteration "
                                f"{progress.iteration}; checkpoint written, continue with --resume")
                break
    return last


def _startup_line(setup_s: Optional[float], first_s: float, iteration_s: float) -> str:
    """Where the time before training went: setup (env, trainer, state), then the envs' reset
    and the wait for the iteration's background compile, then the first iteration itself."""
    setup = "" if setup_s is None else f"setup {setup_s:.1f} s (env, trainer, state), "
    return (f"first iteration after {(setup_s or 0.0) + first_s:.1f} s: {setup}envs reset and "
            f"iteration compile {max(first_s - iteration_s, 0.0):.1f} s, the iteration {iteration_s:.2f} s")


def snapshots_crossed(config: TrainConfig, env_steps: int, steps: Optional[int] = None) -> list[int]:
    """The config's snapshot_steps that the iteration ending at `env_steps` (of `steps` env steps,
    default config.steps_per_iteration) reached first."""
    before = env_steps - (config.steps_per_iteration if steps is None else steps)
    return [s for s in config.snapshot_steps if before < s <= env_steps]


def _walk_line(progress: loop.Progress, walk: dict[str, float], wall_time: float) -> str:
    m = progress.metrics
    return (f"it {progress.iteration} steps {progress.env_steps / 1e6:.1f}M wall {wall_time:.0f}s "
            f"ep_reward {m.get('episode/reward', float('nan')):.2f} ep_len {m.get('episode/length', float('nan')):.0f} "
            f"efall {m.get('episode/fall', float('nan')):.2f} "
            f"pos {m.get('step/reward_positive', float('nan')):.2f} std {m.get('ppo/action_std', float('nan')):.2f} | "
            f"vx@0.5 {walk['walk/vx05/vx']:.3f} fall {walk['walk/vx05/fall']:.2f} | "
            f"vx@0.2 {walk['walk/vx02/vx']:.3f} | yaw@0.5 {walk['walk/yaw05/yaw_rate']:.3f} "
            f"fall {walk['walk/yaw05/fall']:.2f}"
            + (f" | level {m['terrain/level']:.2f}" if "terrain/level" in m else "")
            + _type_levels(m))


def _type_levels(m: dict) -> str:
    """' (rough 6.1 slope_up 4.0 ...)': the curriculum's mean level per terrain type, if logged."""
    per = [(k[len("terrain/level/"):], v) for k, v in m.items() if k.startswith("terrain/level/")]
    return f" ({' '.join(f'{name} {v:.1f}' for name, v in per)})" if per else ""


def _log_command(output_dir: str, argv: Optional[Sequence[str]]) -> None:
    """Appends this run's command line to <output_dir>/commands.log (train.ship reads it)."""
    args = list(sys.argv[1:] if argv is None else argv)
    path = pathlib.Path(output_dir)
    path.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    with open(path / COMMANDS_FILE, "a") as f:
        f.write(f"{stamp} python -m train {shlex.join(args)}\n")


def main(
    argv: Optional[Sequence[str]] = None,
    env: Optional[envs.Env] = None,
    wrap_fn: Optional[environment.WrapFn] = None,
) -> int:
    """The CLI; `env` and `wrap_fn` let tests and scripts pass an env instance."""
    compile_cache.enable()  # a --resume or rerun loads its programs (rl2ac_jax/compile_cache.py)
    try:
        config = parse_args(argv)
        tic = _clock()
        trainer, start, wall_time = setup(config, env, wrap_fn)
        setup_s = _clock() - tic
    except (UsageError, ConfigError, CheckpointError) as e:
        message = str(e).strip().splitlines()
        print(f"error: {message[0] if message else type(e).__name__}", file=sys.stderr)
        return 2
    _log_command(config.output_dir, argv)
    try:
        train(trainer, start, wall_time, setup_s)
    except KeyboardInterrupt:
        print("interrupted; the newest checkpoint is the last one written", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
