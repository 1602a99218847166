"""Saving and restoring the FULL training state (brax's checkpoints drop the optimiser state,
brax issue 655): parameters, Adam state and learning rate, normaliser statistics, PRNG key,
plus env steps and iteration in the JSON beside it. Layout: rl2ac_jax/checkpoint_io.py.

orbax writes each checkpoint into a temporary folder and renames it when complete, and deletes
old ones only after that, so a crash mid-save leaves the previous checkpoint as the newest.
"""

from __future__ import annotations

import datetime
import json
import pathlib
import platform
import shutil
from typing import Any, Optional

import jax
import orbax.checkpoint as ocp

from rl2ac_jax import checkpoint_io
from rl2ac_jax.checkpoint_io import CheckpointError
from rl2ac_jax.policy import META_KEY, policy_meta
from train import curriculum_state
from train.loop import Start, Trainer
from train.state import TrainingState

__all__ = [
    "CheckpointError", "Checkpointer", "FIRST_WALK_SUBDIR", "SNAPSHOTS_SUBDIR", "checkpoint_root",
    "export_policy", "first_walk_dir", "has_first_walk", "make_meta", "restore", "save", "snapshot_dir",
    "write_first_walk", "write_snapshot",
]

SNAPSHOTS_SUBDIR = "snapshots"  # <output_dir>/snapshots/<env steps>/: policy parts kept apart


def checkpoint_root(output_dir: str | pathlib.Path) -> pathlib.Path:
    return pathlib.Path(output_dir).expanduser().absolute() / checkpoint_io.CHECKPOINTS_SUBDIR


def device_description() -> str:
    device = jax.devices()[0]
    return f"{jax.device_count()} x {device.platform}:{device.device_kind}"


def make_meta(
    trainer: Trainer, iteration: int, env_steps: int, wall_time_s: float,
    q_default: Optional[Any] = None,
) -> dict[str, Any]:
    """The checkpoint's JSON: how it was trained, and what `load_policy` needs."""
    config = trainer.config
    return {
        "config": config.to_dict(),
        "seed": config.seed,
        "iteration": int(iteration),
        "env_steps": int(env_steps),
        "wall_time_s": float(wall_time_s),
        "device": device_description(),
        "jax_version": jax.__version__,
        "python_version": platform.python_version(),
        "saved_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "observation_size": dict(trainer.sizes),
        META_KEY: policy_meta(
            config.cenet,
            config.networks,
            obs_size=trainer.sizes["state"],
            action_size=trainer.action_size,
            q_default=q_default,
            obs_clip=config.ppo.obs_clip,
            oracle_velocity=config.ppo.oracle_velocity,
        ),
    }


class Checkpointer:
    """Writes <output_dir>/checkpoints/<iteration>/{state,meta}, keeping the newest `keep`."""

    def __init__(self, output_dir: str | pathlib.Path, keep: int):
        options = ocp.CheckpointManagerOptions(
            max_to_keep=keep,
            create=True,
            cleanup_tmp_directories=True,  # leftovers of a crashed save
            enable_async_checkpointing=False,
        )
        self.root = checkpoint_root(output_dir)
        self._manager = ocp.CheckpointManager(
            self.root,
            options=options,
            item_names=(checkpoint_io.STATE_ITEM, checkpoint_io.META_ITEM),
        )

    def save(self, iteration: int, state: TrainingState, meta: dict[str, Any]) -> pathlib.Path:
        """Writes the checkpoint of `iteration`; returns its folder."""
        self._manager.save(
            iteration,
            args=ocp.args.Composite(
                **{
                    checkpoint_io.STATE_ITEM: ocp.args.StandardSave(state),
                    checkpoint_io.META_ITEM: ocp.args.JsonSave(meta),
                }
            ),
            force=True,
        )
        self._manager.wait_until_finished()
        return self.root / str(iteration)

    def close(self) -> None:
        self._manager.close()

    def __enter__(self) -> "Checkpointer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def save(output_dir: str | pathlib.Path, iteration: int, state: TrainingState,
         meta: dict[str, Any], keep: int = 5) -> pathlib.Path:
    """One-shot save (opens and closes a Checkpointer)."""
    with Checkpointer(output_dir, keep) as checkpointer:
        return checkpointer.save(iteration, state, meta)


def restore(path: str | pathlib.Path, target: TrainingState) -> tuple[Start, dict[str, Any]]:
    """The newest checkpoint under `path` as a Start, and its JSON.

    Args:
      path: a training output folder, a checkpoint root or a step folder.
      target: a TrainingState of the run's structure (e.g. a fresh one); gives dtypes/shardings.

    Raises:
      CheckpointError: missing, corrupt, or of another structure (one-line message).
    """
    state, meta = checkpoint_io.restore(path, target)
    try:
        iteration, env_steps = int(meta["iteration"]), int(meta["env_steps"])
    except (KeyError, TypeError, ValueError) as e:
        step_dir = checkpoint_io.find_checkpoint(path)
        raise CheckpointError(f"checkpoint {step_dir} lacks iteration/env_steps: {e}") from e
    return Start(state=state, iteration=iteration, env_steps=env_steps), meta


def export_policy(src: str | pathlib.Path, dst: str | pathlib.Path) -> pathlib.Path:
    """Copies the policy part (CENet, actor, normaliser statistics + JSON) of a checkpoint to
    `dst` (a step folder), small enough to ship in checkpoints/ (no critic, no Adam state)."""
    tree, meta = checkpoint_io.restore(src)
    meta = {k: v for k, v in meta.items() if k != curriculum_state.META_KEY}  # training tiles
    small = {
        "params": {"cenet": tree["params"]["cenet"], "actor": tree["params"]["actor"]},
        "normalizer": {"mean": tree["normalizer"]["mean"], "std": tree["normalizer"]["std"]},
    }
    dst = pathlib.Path(dst).expanduser().absolute()
    if dst.exists():
        raise ValueError(f"{dst} already exists")
    tmp = dst.with_name(dst.name + ".tmp-export")
    shutil.rmtree(tmp, ignore_errors=True)
    with ocp.StandardCheckpointer() as checkpointer:
        checkpointer.save(tmp / checkpoint_io.STATE_ITEM, small)
    (tmp / checkpoint_io.META_ITEM).mkdir(parents=True)
    with open(tmp / checkpoint_io.META_ITEM / checkpoint_io.META_FILE, "w") as f:
        json.dump(meta, f, indent=2)
    tmp.rename(dst)  # complete or absent
    return dst


def snapshot_dir(output_dir: str | pathlib.Path, env_steps: int) -> pathlib.Path:
    """<output_dir>/snapshots/<env steps, zero-padded to 10 digits> (sorts by env steps)."""
    return pathlib.Path(output_dir).expanduser().absolute() / SNAPSHOTS_SUBDIR / f"{int(env_steps):010d}"


FIRST_WALK_SUBDIR = "first_walk"  # <output_dir>/first_walk/: --snapshot-first-walk's policy


def first_walk_dir(output_dir: str | pathlib.Path) -> pathlib.Path:
    """<output_dir>/first_walk: the policy of the run's first walk check that met the criteria."""
    return pathlib.Path(output_dir).expanduser().absolute() / FIRST_WALK_SUBDIR


def has_first_walk(output_dir: str | pathlib.Path) -> bool:
    """Whether the run folder already keeps its first walking policy (a --resume keeps it)."""
    return bool(checkpoint_io.step_folders(first_walk_dir(output_dir) / checkpoint_io.CHECKPOINTS_SUBDIR))


def write_first_walk(step_dir: str | pathlib.Path, output_dir: str | pathlib.Path) -> pathlib.Path:
    """Keeps the policy part of checkpoint `step_dir` as first_walk_dir(output_dir), loadable by
    every `--checkpoint` flag (complete or absent, as a snapshot)."""
    return _keep_policy(step_dir, first_walk_dir(output_dir))


def write_snapshot(step_dir: str | pathlib.Path, output_dir: str | pathlib.Path,
                   env_steps: int) -> pathlib.Path:
    """Keeps the policy part of checkpoint `step_dir` as snapshot_dir(output_dir, env_steps),
    loadable by every `--checkpoint` flag; an existing snapshot of these env steps stays."""
    return _keep_policy(step_dir, snapshot_dir(output_dir, env_steps))


def _keep_policy(step_dir: str | pathlib.Path, root: pathlib.Path) -> pathlib.Path:
    """The policy part of checkpoint `step_dir` exported to root/checkpoints/<step> (one already
    there stays); returns root, a folder every `--checkpoint` flag loads."""
    step_dir = pathlib.Path(step_dir)
    target = root / checkpoint_io.CHECKPOINTS_SUBDIR / step_dir.name
    if not target.exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        export_policy(step_dir, target)
    return root
