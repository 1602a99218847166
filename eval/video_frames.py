"""The video's frames (eval/video.py): native MuJoCo renders of recorded trajectories, panels side by
side with their labels, written atomically as an animated GIF or WebP.

The A1 MJCF (envs/a1/model.py) with a checkered floor and the payload written into the trunk as
eval/native_a1.py writes it (so the loaded robot looks and weighs like the simulated one), qpos
set, mj_forward, `mujoco.Renderer` with a camera tracking the trunk, headless (MUJOCO_GL=egl
unless set).
"""

from __future__ import annotations

import importlib
import math
import os
from pathlib import Path
from typing import Optional, Sequence

os.environ.setdefault("MUJOCO_GL", "egl")  # headless; before mujoco (and its GL backend) is imported

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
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

PAYLOAD_RGBA = (0.95, 0.55, 0.1, 1.0)
DISTURBED_LEG_RGBA = (0.85, 0.15, 0.1, 1.0)
PAYLOAD_DENSITY = 5000.0  # kg/m^3 of the payload marker (its size only; the mass is the payload's)


class VideoError(ValueError):
    """A bad argument, as one line saying what is valid."""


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
