"""Settings dataclasses as pytrees that validate where a user builds them.

`register` makes a frozen dataclass a pytree whose numeric fields are leaves and whose string
fields are static aux data, and gives it `.replace(**updates)` (a validated copy); its unflatten
rebuilds without running `__post_init__`, because JAX rebuilds with tracers, axis specs or
batched [D, N, ...] leaves, not one robot's settings.
`check` is the one-line validation a `__post_init__` calls on concrete values.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional, Sequence

import jax
import numpy as np


def concrete(x: Any) -> Optional[np.ndarray]:
    """x as a float numpy array, or None when it is a tracer / placeholder (inside vmap etc.)."""
    if x is None or isinstance(x, jax.core.Tracer):
        return None
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        return None


def check(obj: Any, positive: Sequence[str] = (), nonnegative: Sequence[str] = (),
          optional_positive: Sequence[str] = ()) -> None:
    """Raises ValueError("Cls.field=value: must be ...") for the first bad concrete field."""
    name = type(obj).__name__
    rules = [(f, "> 0", lambda v: v > 0) for f in positive]
    rules += [(f, ">= 0", lambda v: v >= 0) for f in nonnegative]
    rules += [(f, "> 0 or None", lambda v: v > 0) for f in optional_positive]
    for field, text, ok in rules:
        value = getattr(obj, field)
        v = concrete(value)
        if v is None:
            continue  # None (optional) or traced: validated where it was built
        if not (np.all(np.isfinite(v)) and np.all(ok(v))):
            raise ValueError(f"{name}.{field}={value!r}: must be {text}")


def register(cls: type, numeric: Sequence[str], static: Sequence[str] = ()) -> None:
    """Registers `cls` (a frozen dataclass) as a pytree: `numeric` leaves, `static` aux data."""
    numeric, static = tuple(numeric), tuple(static)

    def flatten(p):
        children = tuple((jax.tree_util.GetAttrKey(n), getattr(p, n)) for n in numeric)
        return children, tuple(getattr(p, n) for n in static)

    def unflatten(aux, leaves):
        p = object.__new__(cls)
        for n, v in zip(numeric, leaves):
            object.__setattr__(p, n, v)
        for n, v in zip(static, aux):
            object.__setattr__(p, n, v)
        return p

    jax.tree_util.register_pytree_with_keys(cls, flatten, unflatten)
    cls.NUMERIC_FIELDS = numeric
    cls.replace = lambda self, **updates: dataclasses.replace(self, **updates)


def vmap_axes(params: Any, *batched: str) -> Any:
    """A vmap in_axes spec for `params`: axis 0 for the named numeric fields, None for the rest."""
    fields = type(params).NUMERIC_FIELDS
    unknown = set(batched) - set(fields)
    if unknown:
        raise ValueError(f"vmap_axes: unknown {type(params).__name__} fields {sorted(unknown)}; choose from {fields}")
    leaves, treedef = jax.tree_util.tree_flatten(params, is_leaf=lambda x: x is None)
    return jax.tree_util.tree_unflatten(treedef, [0 if n in batched else None for n in fields])


def replace_unchecked(params: Any, **updates: Any) -> Any:
    """A copy with numeric fields replaced, without `__post_init__`: for batched [B] leaves (one
    robot's settings each), which the class would misread as one robot's (e.g. a [B] gamma0 as
    per-joint). Validate each robot's settings with `.replace` first."""
    fields = type(params).NUMERIC_FIELDS
    unknown = set(updates) - set(fields)
    if unknown:
        raise ValueError(f"replace_unchecked: unknown {type(params).__name__} fields {sorted(unknown)}")
    leaves, treedef = jax.tree_util.tree_flatten(params, is_leaf=lambda x: x is None)
    return jax.tree_util.tree_unflatten(treedef, [updates.get(n, v) for n, v in zip(fields, leaves)])
