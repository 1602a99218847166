"""Where a checkpoint lives on disk and how it is read back (orbax); train/checkpoint.py writes it.

Layout, one folder per saved iteration (orbax's CheckpointManager writes it to a temporary
folder and renames it when complete, so a folder named by a bare number is a finished one):

    <root>/<iteration>/state/    the training state pytree (orbax StandardSave)
    <root>/<iteration>/meta/metadata    JSON: config, seed, env steps, wall time, device, ...

A path given to `find_checkpoint` may be a step folder, a root of step folders, or a training
output folder holding `checkpoints/`.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import jax
import orbax.checkpoint as ocp

STATE_ITEM = "state"
META_ITEM = "meta"
META_FILE = "metadata"  # the file orbax's JsonSave writes inside the item folder
CHECKPOINTS_SUBDIR = "checkpoints"  # inside a training output folder


class CheckpointError(ValueError):
    """A checkpoint is missing, incomplete or unreadable; the message is one line."""


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    first = text[0] if text else ""
    first = first if len(first) <= 200 else first[:197] + "..."
    return f"{type(error).__name__}: {first}" if first else type(error).__name__


def step_folders(root: str | pathlib.Path) -> dict[int, pathlib.Path]:
    """Finished step folders under root, {iteration: path}; {} when there are none."""
    root = pathlib.Path(root)
    if not root.is_dir():
        return {}
    return {int(p.name): p for p in root.iterdir() if p.is_dir() and p.name.isdigit()}


def find_checkpoint(path: str | pathlib.Path) -> pathlib.Path:
    """The step folder that `path` names (the latest one when path holds several)."""
    path = pathlib.Path(path).expanduser().absolute()
    if not path.exists():
        raise CheckpointError(f"no checkpoint at {path}")
    if (path / STATE_ITEM).is_dir():
        return path
    for root in (path, path / CHECKPOINTS_SUBDIR):
        steps = step_folders(root)
        if steps:
            return steps[max(steps)]
    raise CheckpointError(f"no checkpoint in {path} (expected <iteration>/{STATE_ITEM}/ folders)")


def read_meta(path: str | pathlib.Path) -> dict[str, Any]:
    """The JSON metadata of the checkpoint that `path` names."""
    step_dir = find_checkpoint(path)
    meta_file = step_dir / META_ITEM / META_FILE
    try:
        with open(meta_file) as f:
            meta = json.load(f)
    except (OSError, ValueError) as e:
        raise CheckpointError(f"unreadable checkpoint metadata {meta_file}: {_one_line(e)}") from e
    if not isinstance(meta, dict):
        raise CheckpointError(f"unreadable checkpoint metadata {meta_file}: not a JSON object")
    return meta


def _local_target(checkpointer, directory):
    """The saved tree as ShapeDtypeStructs on this process's first device.

    A checkpoint records the devices it was saved from (e.g. cuda:0 on the GPU machine); without
    a target, orbax refuses to restore it elsewhere ("Topology mismatch"). The shipped policy is
    trained on a GPU and must load on a CPU, so the target places every array locally.
    """
    sharding = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    tree = checkpointer.metadata(directory).item_metadata.tree
    return jax.tree.map(lambda m: jax.ShapeDtypeStruct(m.shape, m.dtype, sharding=sharding), tree,
                        is_leaf=lambda x: hasattr(x, "shape") and hasattr(x, "dtype"))


def restore(path: str | pathlib.Path, target: Any = None) -> tuple[Any, dict[str, Any]]:
    """Reads (state pytree, metadata) from the checkpoint that `path` names.

    Args:
      path: a step folder, a root of step folders or a training output folder.
      target: a pytree of the saved structure (arrays or jax.ShapeDtypeStruct); the result has
        its structure, dtypes and shardings. None gives nested dicts/lists of arrays.
    """
    step_dir = find_checkpoint(path)
    meta = read_meta(step_dir)
    if target is not None:
        target = jax.tree.map(ocp.utils.to_shape_dtype_struct, target)
    try:
        with ocp.StandardCheckpointer() as checkpointer:
            if target is None:
                target = _local_target(checkpointer, step_dir / STATE_ITEM)
            state = checkpointer.restore(step_dir / STATE_ITEM, target)
    except Exception as e:  # orbax/tensorstore raise many types for a damaged checkpoint
        raise CheckpointError(f"cannot restore checkpoint {step_dir}: {_one_line(e)}") from e
    return state, meta
