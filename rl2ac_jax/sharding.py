"""Splitting a batch of robots over every local device (jax.sharding, one mesh axis "batch").

Batched leaves (leading axis = the batch) are placed with NamedSharding(mesh, P("batch")), the
rest replicated; jitted programs fed such arrays run SPMD on all devices and XLA inserts the
collectives (gradient means, minibatch gathers). On one device this is the identity.

Multi-host: call `jax.distributed.initialize()` first on every host; `jax.devices()` then spans
all hosts and the same mesh shards the batch across them (each host feeds its local part).
"""

from __future__ import annotations

from typing import Any

import jax
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P


def mesh() -> Mesh:
    return Mesh(jax.devices(), ("batch",))


def replicated() -> NamedSharding:
    """The sharding of a leaf held whole on every device."""
    return NamedSharding(mesh(), P())


def check_divisible(name: str, size: int) -> None:
    """One-line error when a batch cannot be split evenly over the devices."""
    n = jax.device_count()
    if size % n:
        raise ValueError(f"{name} ({size}) must be divisible by the {n} devices; use a multiple of {n}")


def shard_batch(tree: Any, batch: int) -> Any:
    """Leaves whose leading axis is `batch` split over the devices; other leaves replicated."""
    if jax.device_count() == 1:
        return tree
    m = mesh()
    split, whole = NamedSharding(m, P("batch")), replicated()

    def put(x):
        if not hasattr(x, "shape"):
            return x
        return jax.device_put(x, split if x.ndim and x.shape[0] == batch else whole)

    return jax.tree_util.tree_map(put, tree)


def replicate(tree: Any) -> Any:
    if jax.device_count() == 1:
        return tree
    whole = replicated()
    return jax.tree_util.tree_map(lambda x: jax.device_put(x, whole) if hasattr(x, "shape") else x, tree)


def place(tree: Any) -> Any:
    """A training state placed as a restored checkpoint holds it: on one device committed to it
    (SingleDeviceSharding, as orbax restores), on several replicated. A fresh run and a --resume
    then feed the jitted programs the same arguments, so the second finds the first's executables
    in the compilation cache instead of compiling its own (a fresh state is uncommitted otherwise)."""
    if jax.device_count() > 1:
        return replicate(tree)
    device = jax.local_devices()[0]
    return jax.tree_util.tree_map(lambda x: jax.device_put(x, device) if hasattr(x, "shape") else x, tree)
