"""The evaluation's jitted programs, built once per process and keyed by all that changes them.

A Program is the jitted batched reset (jit the batched reset before its output feeds another jit:
an unjitted batched reset runs op by op) and the jitted rollout (eval/rollout.py, Algorithm 1 at 50 Hz / 1 kHz) for one
batch. What a program closes over, and therefore its cache key:

- the env's whole EnvConfig (frozen, hashable: law, variant, terrain, actuator randomization,
  noise, ...); the env itself is built here from it and cached under the same config;
- the batch's shapes and dtypes (its B, its Params structure);
- the batch's model `in_axes` and the law Params' vmap `axes` (static: a program vmapped over one
  set of batched fields is wrong for another);
- the number of policy steps and the per-step record factory (rollout.record by default).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Optional

import jax
import numpy as np

from envs.a1 import config as config_lib
from envs.a1.env import A1Env, EnvConfig, VmapEnv
from eval import rollout as rollout_lib
from eval.batch import Batch

_ENVS: dict = {}
_PROGRAMS: dict = {}


# Newton iterations of the contact solve on a terrain grid. EnvConfig's 3 are converged in a gait on
# flat ground, but not on stairs: the rough policy's forward climb of the 0.15 m flight at 1 ms
# reached the top for 0.19 of 16 robots with 3 iterations, 0.50 with 5, 0.69 with 10 and 0.62 with 20
# (benchmarks/RESULTS.md, "5491, and the stairs need 10 solver iterations").
TERRAIN_SOLVER_ITERATIONS = 10


# The evaluation's fall rule: a robot is down when a trunk corner touches the ground or the trunk
# tilts past tilt_limit (legged_gym's A1 ends an episode on base contact alone). Training also
# ends an episode when the trunk origin sinks below EnvConfig.termination.fall_height (0.12 m); in evaluation
# that rule is off, because it ends robots that walk on: under 19 kg at the paper's settings on
# the paper-scale policy (256 robots x 10 s, studies/fall_anatomy.py) 21 of the 59 Baseline
# robots it ended and 4 of the 9 Proposed ones walked on (trunk origin at 0.12-0.17 and
# 0.17-0.25 m, 5th-95th percentile; at 0.16 and 0.48 m/s), as the paper's loaded Baseline does
# ("the CoM severely lowered"). fall_height=... in `overrides` puts the training rule back.
EVAL_FALL_HEIGHT = 0.0  # m; 0: the env has no height rule


def eval_config(law: str = "rl2ac", variant: str = "diagonal", terrain: str = "flat", **overrides) -> EnvConfig:
    """The evaluation env: one episode per robot (no auto-reset, no time limit), the law to test,
    the evaluation's fall rule (EVAL_FALL_HEIGHT: trunk contact or tilt); on a terrain grid with
    TERRAIN_SOLVER_ITERATIONS unless `overrides` sets solver_iterations."""
    if terrain != "flat":
        overrides.setdefault("solver_iterations", TERRAIN_SOLVER_ITERATIONS)
    overrides.setdefault("fall_height", EVAL_FALL_HEIGHT)
    return config_lib.replace(EnvConfig(law=law, variant=variant, auto_reset=False, episode_length=10**9),
                              terrain=terrain, **overrides)


def env(config: EnvConfig) -> A1Env:
    """The A1Env of `config`, built once per process."""
    if config not in _ENVS:
        _ENVS[config] = A1Env(config)
    return _ENVS[config]


def axes_key(tree) -> tuple:
    """A hashable key of a vmap in_axes pytree: its structure and its leaves (0 / None)."""
    leaves, treedef = jax.tree_util.tree_flatten(tree, is_leaf=lambda x: x is None)
    return treedef, tuple(leaves)  # a PyTreeDef hashes and compares by structure and aux data


def shapes_key(tree) -> tuple:
    """A hashable key of a pytree of arrays (and Python scalars): its structure and each leaf's
    shape and dtype."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return treedef, tuple((np.shape(x), str(getattr(x, "dtype", type(x).__name__))) for x in leaves)


@dataclasses.dataclass(frozen=True)
class Program:
    reset: Callable  # jit(model, keys, disturbance, params, command, adapt, tiles) -> State [B]
    rollout: Callable  # jit(policy, model, state) -> (final State, records [T, B, ...])

    def start(self, batch: Batch):
        """The batch's initial states [B]."""
        return self.reset(*batch.reset_args())


def key(config: EnvConfig, batch: Batch, steps: int, record: Optional[Callable] = None) -> tuple:
    """Everything the program of (config, batch, steps, record) depends on."""
    return (config, shapes_key(batch.reset_args()), axes_key(batch.in_axes), axes_key(batch.axes), int(steps),
            record)


def compiled(config: EnvConfig, batch: Batch, steps: int, record: Optional[Callable] = None) -> Program:
    """The Program for `batch` on env `config` over `steps` policy steps, built once per key.

    record: (env, in_axes) -> record_fn (rollout.make_rollout's), e.g. rollout.record (default).
    """
    record = record or rollout_lib.record
    return memo(key(config, batch, steps, record), lambda: _build(env(config), batch.in_axes, batch.axes, steps, record))


def memo(k: tuple, build: Callable):
    """build() once per process for the key k, kept in this module's cache of programs (which the
    tests clear after each file): the sweeps' Programs, and the tuning's loss functions and their
    jitted programs (eval/tune/loss.py)."""
    if k not in _PROGRAMS:
        _PROGRAMS[k] = build()
    return _PROGRAMS[k]


def _build(e: A1Env, in_axes: Any, axes: Any, steps: int, record: Callable) -> Program:
    flat = e.config.terrain.kind == "flat"
    reset = jax.jit(lambda m, k, d, p, cm, a, t: VmapEnv(e, m, in_axes).reset(
        k, d, p, axes, cm, a, tile=None if flat else t))
    return Program(reset, rollout_lib.make_rollout(e, in_axes, steps, record(e, in_axes)))
