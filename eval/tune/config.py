"""The tuning experiment's settings (`TuneConfig`, one per run, from the `--tune-*` flags) and its
constants: seeds, batch sizes, where Adam starts."""

from __future__ import annotations

import dataclasses

import numpy as np

# Disturbances `--experiment tune` tunes on: the experiment whose "proposed" condition it takes.
TUNE_DISTURBANCES = ("heavy_load", "leg_torque", "lateral_torque", "slow_motion")
ES_STREAM = 0x7E5  # fold_in tag of the smoothed gradient's perturbations
HELD_OUT_SEED_OFFSET = 1000  # held-out robots: seed + this (training step i: seed + i)
VALIDATION_SEED_OFFSET = 500  # robots that score every Adam iterate, to pick one: seed + this
GRID_ROBOTS = 4096  # robots per vmapped batch of grid points (16 points of 256 robots)
START_FROM = ("grid", "paper")  # where the gradient steps start
START_FLOOR = 0.05  # a grid point's zero setting (kappa = 0: no composite term) starts Adam here
SELECT_ALPHA = 0.05  # selection: the family-wise one-sided level of "this iterate beats the start"


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """One tuning run: robots and horizon per rollout, Adam's steps and learning rate, the
    truncation window, the gradient (`method` "ad" pathwise, "es" smoothed at `sigma` from `pairs`
    antithetic pairs), where Adam starts (`start`), seed and RL2AC variant. Bad values are a
    ValueError that names the flag."""

    num_robots: int = 256
    seconds: float = 5.0
    steps: int = 30
    lr: float = 0.1
    window: int = 0
    seed: int = 0
    variant: str = "diagonal"
    method: str = "ad"
    sigma: float = 0.1
    pairs: int = 8
    start: str = "grid"

    def __post_init__(self):
        if not 1 <= self.steps < VALIDATION_SEED_OFFSET:
            raise ValueError(f"tune: --tune-steps={self.steps} must be in [1, {VALIDATION_SEED_OFFSET}) (step i "
                             f"draws the robots of seed + i; the validation robots are seed + {VALIDATION_SEED_OFFSET})")
        if not self.lr > 0:
            raise ValueError(f"tune: --tune-lr={self.lr} must be > 0")
        if self.window < 0:
            raise ValueError(f"tune: --tune-window={self.window} must be >= 0 (0: the whole horizon)")
        if self.start not in START_FROM:
            raise ValueError(f"tune: --tune-from={self.start!r} must be one of {', '.join(START_FROM)}")


def _finite_or_none(x):
    """A float for results.json, None where not finite (strict JSON has no NaN)."""
    x = float(x)
    return x if np.isfinite(x) else None


def _round(x):
    return None if x is None else round(x, 2)
