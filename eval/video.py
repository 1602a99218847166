"""`python -m eval.video`: Baseline beside Proposed under one of the paper's disturbances, as a GIF.

    python -m eval.video --experiment heavy_load --out docs/figures/heavy_load.gif
    python -m eval.video --experiment leg_torque --checkpoint untrained --seconds 2 --out /tmp/leg.webp

What it shows: one panel per mode (default "baseline", PD only, beside "proposed", RL2AC), the
same robot in each (same seed and robot index: the same start pose, heading, Table II actuator
factors and observation noise, eval/batch.py), under the experiment's disturbance at the
condition the paper shows (DEFAULT_CONDITION: 19 kg for heavy_load, the RF-leg torque for
leg_torque, ...; `--condition` picks another of the experiment's conditions). Each panel is
labelled with the mode, the disturbance, the time, the robot's forward velocity and whether it
has fallen; a payload is drawn as an orange box on the trunk, a disturbed leg in red.

How: the trajectories come from the sweeps' own batched MJX rollout (eval/programs.py,
eval/rollout.py; one robot per mode, each mode's law in its program) with a record of the base
qpos at every policy step (50 Hz). The frames are native MuJoCo renders (eval/video_frames.py).
Frames are subsampled to --fps, panels put side by side, and the animation written
atomically as GIF or, for a .webp suffix, animated WebP (Pillow; no ffmpeg needed).

Flat-ground experiments only (the terrain experiments' heightfields are not rendered here).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import tyro

from envs.a1 import constants
from envs.a1 import disturbance as disturbance_lib
from eval.video_frames import (  # noqa: F401  (DISTURBED_LEG_RGBA: importable from here, as before)
    DISTURBED_LEG_RGBA, FORMATS, VideoError, frame_indices, frames_side_by_side, render_model, render_trajectory,
    save_animation)

POLICY_DT = constants.SIM_DT * 20  # s, the 50 Hz policy step the trajectory is recorded at

# The condition each experiment's video shows by default: the one of the paper's figure.
DEFAULT_CONDITION = {
    "heavy_load": "payload_19kg",  # Fig. 6-8
    "leg_torque": "rf_torque",  # Fig. 11-14
    "lateral_torque": "dumbbell_3kg_right",  # Fig. 15-18
    "slow_motion": "cmd_0.20",  # Fig. 19
    "payload_sweep": "payload_+15kg",  # the heaviest of Fig. 10
    "compensators": "payload_19kg",
}
MODE_TITLES = {"original": "Original (PD, undisturbed)", "baseline": "Baseline (PD)", "proposed": "Proposed (RL2AC)"}


# ---- the condition -------------------------------------------------------------------------------


def condition(experiment: str, name: Optional[str] = None):
    """The sweeps.Condition a video of `experiment` shows (DEFAULT_CONDITION, or `name`)."""
    from eval import registry

    if experiment not in DEFAULT_CONDITION:
        raise VideoError(f"unknown experiment {experiment!r} for a video (flat-ground sweeps only); "
                         f"choose from: {', '.join(DEFAULT_CONDITION)}")
    conds = {cd.name: cd for cd in registry.REGISTRY[experiment].conditions() if cd.terrain is None}
    name = name or DEFAULT_CONDITION[experiment]
    if name not in conds:
        raise VideoError(f"unknown condition {name!r} of {experiment}; choose from: {', '.join(conds)}")
    return conds[name]


def with_settings(cond, **overrides):
    """`cond` with RL2AC's numeric settings replaced where given (None keeps the experiment's)."""
    given = {k: float(v) for k, v in overrides.items() if v is not None}
    bad = [k for k, v in given.items() if not (v > 0 or (k == "kappa" and v == 0))]
    if bad:
        raise VideoError(f"--{bad[0].replace('_', '-')} must be > 0 (kappa >= 0) (got {given[bad[0]]})")
    settings = {**cond.settings, **given}
    if settings.get("gamma0", 1.0) >= settings.get("k0", float("inf")):
        raise VideoError(f"--gamma0 must be below --k0 (Eq. 14; got gamma0 {settings.get('gamma0', 1.0)}, "
                         f"k0 {settings['k0']})")
    return dataclasses.replace(cond, settings=settings)


def check_modes(modes: Sequence[str]) -> tuple[str, ...]:
    from eval.sweeps import MODES

    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise VideoError(f"unknown mode {bad[0] if bad else ''!r}; choose from: {', '.join(MODES)}")
    return tuple(modes)


def describe(dist: disturbance_lib.Disturbance) -> str:
    """A short label of a disturbance: '19 kg payload', 'FR leg torque [-10.3, 4.82, 5.88] Nm', ..."""
    parts = []
    mass, offset = float(dist.payload_mass), np.asarray(dist.payload_offset, np.float64)
    if mass != 0.0:
        where = f" at ({', '.join(f'{x:+.2f}' for x in offset)}) m" if np.any(offset != 0) else ""
        parts.append(f"{mass:g} kg payload{where}")
    tau = np.asarray(dist.joint_torque, np.float64).reshape(4, 3)
    for leg, t in zip(constants.LEG_NAMES, tau):
        if np.any(t != 0):
            parts.append(f"{leg} leg torque [{', '.join(f'{x:g}' for x in t)}] Nm")
    fric, strength = np.asarray(dist.joint_friction), np.asarray(dist.motor_strength)
    if np.any(fric != 0) or np.any(np.asarray(dist.joint_damping) != 0):
        parts.append(f"joint friction {float(fric.mean()):g} Nm")
    if np.any(strength != 1):
        parts.append(f"motors x{float(strength.mean()):g}")
    push = np.asarray(dist.push_force, np.float64)
    if np.any(push != 0):
        parts.append(f"push ({', '.join(f'{x:g}' for x in push)}) N")
    return ", ".join(parts) or "no disturbance"


# ---- the trajectories (the sweeps' batched MJX rollout) ------------------------------------------


def record(env, in_axes):
    """The record factory of rollout.make_rollout: per policy step, qpos [B, 19], v_x [B], alive [B]."""
    del env, in_axes

    def rec(model, state, out, alive):
        return {"qpos": state.pipeline_state.qpos, "vx": state.obs["velocity"][:, 0], "alive": alive}

    return rec


def simulate(cond, modes: Sequence[str], policy, seconds: float, seed: int = 0, robot: int = 0,
             variant: str = "diagonal") -> dict[str, dict[str, np.ndarray]]:
    """One robot per mode (robot `robot` of seed `seed`: the same robot in every mode) under `cond`:
    {mode: {"qpos": [T + 1, 19], "vx": [T + 1], "alive": [T + 1]}}, the reset state first, then
    one entry per 50 Hz policy step. Robots of one law share one batched program (sweeps.run's)."""
    import jax

    from eval import batch as batch_lib
    from eval import programs, sweeps

    cond = dataclasses.replace(cond, modes=tuple(modes))
    groups, rows = sweeps.rows([cond], 1)
    rows = [dataclasses.replace(r, robot=robot) for r in rows]
    out = {}
    for config, indices in sweeps.programs_of(groups, rows, variant).items():
        members = [rows[i] for i in indices]
        env = programs.env(config)
        steps = max(1, int(round(seconds / env.dt)))
        b = batch_lib.build(env, members, seed)
        program = programs.compiled(config, b, steps, record)
        state = program.start(b)
        _, rec = program.rollout(policy, b.model, state)
        rec = jax.tree_util.tree_map(np.asarray, rec)
        first = {"qpos": np.asarray(state.pipeline_state.qpos), "vx": np.asarray(state.obs["velocity"][:, 0]),
                 "alive": np.ones(b.size, np.float32)}
        for i, r in enumerate(members):
            out[groups[r.group][1]] = {k: np.concatenate([first[k][None, i], rec[k][:, i]]) for k in rec}
    return {m: out[m] for m in modes}


def panel_labels(mode: str, dist_label: str, traj: dict, idx: np.ndarray, dt: float, title: str = "") -> list[str]:
    """One label per frame: the mode (title, default MODE_TITLES'), the disturbance, time, v_x and
    whether the robot has fallen."""
    alive = traj["alive"]
    fell = np.flatnonzero(alive < 0.5)
    t_fall = fell[0] * dt if fell.size else None
    out = []
    for k in idx:
        status = f"  fell at {t_fall:.1f} s" if t_fall is not None and k * dt >= t_fall else ""
        out.append(f"{title or MODE_TITLES.get(mode, mode)}\n{dist_label}\nt {k * dt:4.1f} s  v_x {traj['vx'][k]:+.2f} m/s"
                   + status)
    return out


def mode_title(mode: str, cond, overridden: Sequence[str] = ()) -> str:
    """A panel's title: MODE_TITLES', with the RL2AC settings given on the command line, if any."""
    from eval import sweeps

    title = MODE_TITLES.get(mode, mode)
    spec = sweeps.MODE_SPECS[mode]
    if not overridden or not (spec.adapt and spec.law.startswith("rl2ac")):
        return title
    names = {"kappa": "kappa", "lambda0": "lambda0", "k0": "k0", "gamma0": "Gamma0"}  # the font has no Greek
    s = sweeps.mode_settings(cond, mode)
    return title + ", " + ", ".join(f"{names[k]} {s[k]:g}" for k in overridden)


# ---- the command ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Args:
    experiment: str = "heavy_load"
    """Experiment whose disturbance to show (DEFAULT_CONDITION's: heavy_load, leg_torque, ...)."""
    condition: Optional[str] = None
    """One of the experiment's conditions; default the paper's (e.g. payload_19kg)."""
    modes: tuple[str, ...] = ("baseline", "proposed")
    """One panel per mode, left to right (eval/sweeps.py MODE_SPECS)."""
    checkpoint: Optional[str] = None
    """Policy checkpoint; default the shipped one; 'untrained' for random weights (smoke runs)."""
    seconds: float = 6.0
    """Simulated seconds."""
    fps: float = 25.0
    """Frames per second of the video (at most the policy's 50)."""
    width: int = 320
    """Width of one panel, pixels."""
    height: int = 240
    """Height of one panel, pixels."""
    seed: int = 0
    robot: int = 0
    """Which paired robot of the seed (its start pose, heading and actuator factors)."""
    variant: str = "diagonal"
    """RL2AC variant: diagonal or full."""
    distance: float = 1.3
    """Camera distance from the trunk, m."""
    azimuth: float = 120.0
    """Camera azimuth from the robot's initial heading, deg (120: ahead, on its right)."""
    kappa: Optional[float] = None
    """RL2AC's κ (Eq. 11) for the proposed panel; default the experiment's (PAPER_SETTINGS)."""
    lambda0: Optional[float] = None
    """RL2AC's λ0 (Eq. 13); default the experiment's."""
    k0: Optional[float] = None
    """RL2AC's k0, the bound on ‖Γ‖ (Eq. 14); default the experiment's."""
    gamma0: Optional[float] = None
    """RL2AC's initial gain Γ0 (must stay below k0, Eq. 14); default the experiment's."""
    out: str = "docs/figures/heavy_load.gif"
    """Output file, .gif or .webp."""


def _error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = tyro.cli(Args, args=argv)
    try:
        cond = with_settings(condition(args.experiment, args.condition), kappa=args.kappa,
                             lambda0=args.lambda0, k0=args.k0, gamma0=args.gamma0)
        modes = check_modes(args.modes)
        if not args.seconds > 0 or args.width < 16 or args.height < 16 or args.robot < 0:
            raise VideoError(f"--seconds must be > 0, --width and --height >= 16, --robot >= 0 (got "
                             f"{args.seconds}, {args.width}, {args.height}, {args.robot})")
        if args.variant not in ("diagonal", "full"):
            raise VideoError(f"--variant must be 'diagonal' or 'full' (got {args.variant!r})")
        if Path(args.out).suffix.lower() not in FORMATS:
            raise VideoError(f"--out must end in {' or '.join(FORMATS)} (got {args.out!r})")
        frame_indices(2, POLICY_DT, args.fps)
    except VideoError as e:
        return _error(str(e))
    from eval import policies, sweeps

    overridden = [k for k in ("kappa", "lambda0", "k0", "gamma0") if getattr(args, k) is not None]
    policy, label = policies.resolve_or_exit(args.checkpoint)
    t0 = time.perf_counter()
    trajs = simulate(cond, modes, policy, args.seconds, args.seed, args.robot, args.variant)
    t_sim = time.perf_counter() - t0
    idx = frame_indices(next(iter(trajs.values()))["qpos"].shape[0], POLICY_DT, args.fps)
    panels, labels, models = [], [], {}
    for mode in modes:
        dist = cond.disturbance if sweeps.MODE_SPECS[mode].disturbed else None
        key = "disturbed" if dist is not None else "nominal"
        if key not in models:
            models[key] = render_model(dist, args.width, args.height)
        panels.append(render_trajectory(models[key], trajs[mode]["qpos"][idx], args.width, args.height,
                                        distance=args.distance, azimuth=args.azimuth))
        labels.append(panel_labels(mode, describe(dist) if dist is not None else "no disturbance", trajs[mode], idx,
                                   POLICY_DT, title=mode_title(mode, cond, overridden)))
    path = save_animation(frames_side_by_side(panels, labels), args.out, args.fps)
    print(f"wrote {path}: {len(idx)} frames at {args.fps:g} fps, {len(modes)} x {args.width}x{args.height} "
          f"({args.experiment}/{cond.name}, policy {label}; rollout {t_sim:.1f} s, total "
          f"{time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
