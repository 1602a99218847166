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
qpos at every policy step (50 Hz). The frames are native MuJoCo: the A1 MJCF
(envs/a1/model.py) with a checkered floor and the payload written into the trunk as
eval/native_a1.py writes it (so the loaded robot looks and weighs like the simulated one), qpos
set, mj_forward, `mujoco.Renderer` with a camera tracking the trunk, headless (MUJOCO_GL=egl
unless set). Frames are subsampled to --fps, panels put side by side, and the animation written
atomically as GIF or, for a .webp suffix, animated WebP (Pillow; no ffmpeg needed).

Flat-ground experiments only (the terrain experiments' heightfields are not rendered here).
"""

from __future__ import annotations

import importlib
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless; before mujoco (and its GL backend) is imported

import dataclasses  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Optional, Sequence  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import tyro  # noqa: E402
from PIL import Image, ImageDraw, ImageFont  # noqa: E402


def _select_gl_backend() -> None:
    """mujoco picks its GL backend from MUJOCO_GL when it is first imported; if that happened
    before the variable was set (another module imported mujoco first), re-read it."""
    from mujoco.rendering.classic import gl_context

    wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
    if getattr(gl_context, "_MUJOCO_GL", wanted) != wanted:
        importlib.reload(gl_context)


_select_gl_backend()

from envs.a1 import constants  # noqa: E402
from envs.a1 import disturbance as disturbance_lib  # noqa: E402
from envs.a1 import model as a1_model  # noqa: E402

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
PAYLOAD_RGBA = (0.95, 0.55, 0.1, 1.0)
DISTURBED_LEG_RGBA = (0.85, 0.15, 0.1, 1.0)
PAYLOAD_DENSITY = 5000.0  # kg/m^3 of the payload marker (its size only; the mass is the payload's)


class VideoError(ValueError):
    """A bad argument, as one line saying what is valid."""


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


# ---- rendering (native MuJoCo) -------------------------------------------------------------------


def render_model(dist: Optional[disturbance_lib.Disturbance] = None, width: int = 320, height: int = 240) -> mujoco.MjModel:
    """The A1 MJCF for rendering: a checkered floor, the payload of `dist` written into the trunk as
    eval/native_a1.py writes it (mass, CoM, inertia; mj_setConst) and drawn as a box on it, the
    legs under an external joint torque tinted red, an offscreen buffer of at least width x height."""
    spec = mujoco.MjSpec.from_file(str(constants.xml_path()))
    spec.add_texture(name="checker", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     width=256, height=256, rgb1=[0.62, 0.66, 0.7], rgb2=[0.45, 0.49, 0.53])
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     width=64, height=64, rgb1=[0.55, 0.7, 0.85], rgb2=[0.1, 0.12, 0.15])
    mat = spec.add_material(name="checker", texrepeat=[2, 2], texuniform=True)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "checker"
    floor = spec.geom(constants.FLOOR_GEOM)
    floor.material, floor.rgba = "checker", [1.0, 1.0, 1.0, 1.0]
    mass = 0.0 if dist is None else float(dist.payload_mass)
    offset = np.zeros(3) if dist is None else np.asarray(dist.payload_offset, np.float64)
    if mass > 0:  # the payload marker: a box of PAYLOAD_DENSITY on top of the trunk, over the payload
        top = constants.TRUNK_HALF_EXTENTS[2]
        hx, hy = 0.09, 0.07
        hz = max(0.005, mass / PAYLOAD_DENSITY / (8 * hx * hy))
        trunk = spec.body(constants.TRUNK_BODY)
        trunk.add_geom(name="payload_marker", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz],
                       pos=[offset[0], offset[1], top + hz], contype=0, conaffinity=0, group=1, density=0.0,
                       rgba=list(PAYLOAD_RGBA))
        if np.hypot(offset[0], offset[1]) > max(hx, hy):  # off the trunk: a rod from the trunk to it
            trunk.add_geom(name="payload_rod", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.008, 0, 0],
                           fromto=[0, 0, top, offset[0], offset[1], top + hz], contype=0, conaffinity=0,
                           group=1, density=0.0, rgba=list(PAYLOAD_RGBA))
    m = spec.compile()
    if dist is not None and (mass != 0.0 or np.any(offset != 0.0)):  # as eval/native_a1.py NativeA1
        loaded = a1_model.add_payload(a1_model.load_mjx_model(a1_model.load_mj_model()), mass,
                                      offset.astype(np.float32))
        for f in a1_model.PAYLOAD_FIELDS:
            getattr(m, f)[:] = np.asarray(getattr(loaded, f), np.float64)
        mujoco.mj_setConst(m, mujoco.MjData(m))
    if dist is not None:
        tau = np.asarray(dist.joint_torque)
        bodies = {int(m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)])
                  for n, t in zip(constants.JOINT_NAMES, tau) if t != 0}
        for g in range(m.ngeom):
            if int(m.geom_bodyid[g]) in bodies and int(m.geom_group[g]) == 1:
                m.geom_rgba[g] = DISTURBED_LEG_RGBA
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), int(width))
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), int(height))
    m.vis.headlight.ambient[:] = 0.35
    m.vis.headlight.diffuse[:] = 0.6
    return m


def heading(qpos: np.ndarray) -> float:
    """The yaw (rad) of a qpos [19] (its base quaternion; envs/a1/model.py `yaw`)."""
    return float(a1_model.yaw(np.asarray(qpos[3:7], np.float32)))


def render_trajectory(model: mujoco.MjModel, qpos: np.ndarray, width: int = 320, height: int = 240,
                      distance: float = 1.3, elevation: float = -18.0, azimuth: float = 120.0) -> np.ndarray:
    """Frames [T, height, width, 3] uint8 of qpos [T, nq]: a camera tracking the trunk from
    `distance` m, `elevation` deg, `azimuth` deg from the robot's heading at frame 0 (120: ahead
    of it on its right, the FR side)."""
    qpos = np.asarray(qpos, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must be [T, {model.nq}] (got {list(qpos.shape)})")
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, constants.TRUNK_BODY)
    cam.distance, cam.elevation = distance, elevation
    cam.azimuth = math.degrees(heading(qpos[0])) + azimuth
    frames = np.empty((qpos.shape[0], height, width, 3), np.uint8)
    with mujoco.Renderer(model, height, width) as renderer:
        for i, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, cam)
            frames[i] = renderer.render()
    return frames


# ---- composing and writing -----------------------------------------------------------------------


def frame_indices(num_states: int, dt: float, fps: float) -> np.ndarray:
    """Indices into a trajectory of num_states states dt apart that sample it at `fps`."""
    if not 0 < fps <= 1.0 / dt + 1e-9:
        raise VideoError(f"--fps must be in (0, {1.0 / dt:g}], the policy rate (got {fps:g})")
    duration = (num_states - 1) * dt
    times = np.arange(int(math.floor(duration * fps + 1e-9)) + 1) / fps
    return np.minimum(np.round(times / dt).astype(int), num_states - 1)


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the bitmap font, one size
        return ImageFont.load_default()


def frames_side_by_side(panels: Sequence[np.ndarray], labels: Sequence) -> list[Image.Image]:
    """Panels [T, H, W, 3] (all the same shape) left to right, panel 0 leftmost, as T RGB images
    [H, n W]; labels[i] is panel i's text (lines split by newlines), one str for every frame or a
    sequence of T strs, written at its top left in white on a black outline."""
    panels = [np.asarray(p, np.uint8) for p in panels]
    if not panels or len(labels) != len(panels):
        raise ValueError(f"{len(panels)} panels and {len(labels)} labels: need one label per panel")
    shape = panels[0].shape
    if any(p.shape != shape for p in panels) or len(shape) != 4 or shape[-1] != 3:
        raise ValueError(f"panels must all be [T, H, W, 3] of one shape (got {[list(p.shape) for p in panels]})")
    T, H, W, _ = shape
    per_frame = [[lab] * T if isinstance(lab, str) else list(lab) for lab in labels]
    if any(len(lab) != T for lab in per_frame):
        raise ValueError(f"a label sequence must have one str per frame ({T})")
    font = _font(max(10, H // 20))
    strip = np.concatenate(panels, axis=2)  # [T, H, n W, 3]
    out = []
    for t in range(T):
        im = Image.fromarray(strip[t])
        draw = ImageDraw.Draw(im)
        for i in range(len(panels)):
            if per_frame[i][t]:
                draw.multiline_text((i * W + 6, 4), per_frame[i][t], fill=(255, 255, 255), font=font,
                                    stroke_width=2, stroke_fill=(0, 0, 0))
            if i:
                draw.line([(i * W, 0), (i * W, H - 1)], fill=(20, 20, 20), width=2)
        out.append(im)
    return out


FORMATS = {".gif": "GIF", ".webp": "WEBP"}


def _shared_palette(frames: Sequence[Image.Image], colors: int = 192) -> list[Image.Image]:
    """The frames in one adaptive palette made from the first, middle and last frame."""
    picks = [frames[0], frames[len(frames) // 2], frames[-1]]
    ref = Image.fromarray(np.concatenate([np.asarray(f) for f in picks], axis=0))
    pal = ref.quantize(colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    return [f.quantize(palette=pal, dither=Image.Dither.NONE) for f in frames]


def save_animation(frames: Sequence[Image.Image], path, fps: float) -> Path:
    """Writes frames as an animated GIF (or WebP, by the suffix) at `fps`, looping, atomically
    (a temp file beside it, then os.replace). GIF keeps durations in 10 ms units and merges
    consecutive identical frames (Pillow), so a static scene gives fewer frames."""
    path = Path(path)
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise VideoError(f"--out must end in {' or '.join(FORMATS)} (got {path.name!r})")
    if not frames:
        raise ValueError("no frames to save")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    frames = [f.convert("RGB") for f in frames]
    extra = {"quality": 80}
    if fmt == "GIF":  # one palette for all frames, no dithering: no flicker, about half the size
        frames, extra = _shared_palette(frames), {"optimize": True}
    try:
        frames[0].save(tmp, format=fmt, save_all=True, append_images=frames[1:],
                       duration=int(round(1000.0 / fps)), loop=0, **extra)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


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
