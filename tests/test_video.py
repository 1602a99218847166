"""eval/video.py: rendering, composing and writing the Baseline-beside-Proposed video, and its CLI errors."""

import numpy as np
import pytest
from PIL import Image, features

from envs.a1 import constants as c
from envs.a1 import disturbance as D
from eval import video as V


def _need_gl():
    """Skip when no offscreen GL context can be made (MUJOCO_GL=egl needs libEGL, e.g. mesa)."""
    import mujoco

    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="sphere" size="0.1"/></worldbody></mujoco>')
    try:
        with mujoco.Renderer(m, 8, 8):
            pass
    except Exception as e:  # noqa: BLE001 - whatever the backend raises
        pytest.skip(f"no offscreen GL context (MUJOCO_GL={__import__('os').environ.get('MUJOCO_GL')}): "
                    f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")


def test_render_trajectory_shape_and_motion():
    _need_gl()
    m = V.render_model(None, 64, 48)
    home = np.array(m.key(c.HOME_KEYFRAME).qpos)
    moved = home.copy()
    moved[7:19] += np.tile([0.3, 0.4, -0.4], 4)  # every leg moves; the trunk (camera target) stays
    frames = V.render_trajectory(m, np.stack([home, home, moved]), width=64, height=48)
    assert frames.shape == (3, 48, 64, 3) and frames.dtype == np.uint8
    assert frames[0].std() > 5  # not a blank image
    np.testing.assert_array_equal(frames[0], frames[1])  # same pose, same picture
    assert np.abs(frames[2].astype(int) - frames[0]).mean() > 1.0  # the legs moved
    with pytest.raises(ValueError, match="qpos must be"):
        V.render_trajectory(m, home[None, :7])


def test_render_model_carries_the_payload_as_native_a1_does():
    from eval.native_a1 import NativeA1, numpy_disturbance

    dist = D.payload(19.0)
    m = V.render_model(dist)
    native = NativeA1(numpy_disturbance(dist)).model
    np.testing.assert_allclose(m.body_mass.sum(), 12.453 + 19.0, atol=1e-4)
    for f in ("body_mass", "body_ipos", "body_inertia", "body_subtreemass"):
        np.testing.assert_allclose(getattr(m, f), getattr(native, f), atol=1e-6, err_msg=f)
    import mujoco

    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "payload_marker") >= 0
    assert mujoco.mj_name2id(V.render_model(None), mujoco.mjtObj.mjOBJ_GEOM, "payload_marker") < 0
    # the leg under the external torque is drawn red, the others are not
    leg = V.render_model(D.leg_torque("FR"))
    rgba = {leg.geom(i).name: tuple(leg.geom_rgba[i]) for i in range(leg.ngeom)}
    assert rgba["FR_calf_visual"] == pytest.approx(V.DISTURBED_LEG_RGBA)
    assert rgba["FL_calf_visual"] != pytest.approx(V.DISTURBED_LEG_RGBA)


def test_side_by_side_puts_panel_0_left_and_labels_each():
    T, H, W = 2, 40, 50
    red = np.zeros((T, H, W, 3), np.uint8)
    red[..., 0] = 200
    blue = np.zeros((T, H, W, 3), np.uint8)
    blue[..., 2] = 200
    frames = V.frames_side_by_side([red, blue], ["", ["one", "two"]])
    assert len(frames) == T and all(f.size == (2 * W, H) and f.mode == "RGB" for f in frames)
    a = np.asarray(frames[0])
    np.testing.assert_array_equal(a[H - 5, W // 2], [200, 0, 0])  # panel 0 on the left
    np.testing.assert_array_equal(a[H - 5, W + W // 2], [0, 0, 200])  # panel 1 on the right
    assert (a[:, : W - 2] == [200, 0, 0]).all()  # no label on panel 0
    assert (a[:20, W + 2 :].min(-1) > 150).any()  # white label text on panel 1
    assert not np.array_equal(np.asarray(frames[0]), np.asarray(frames[1]))  # per-frame labels
    with pytest.raises(ValueError, match="one label per panel"):
        V.frames_side_by_side([red, blue], ["x"])


@pytest.mark.parametrize("suffix", [".gif", ".webp"])
def test_animation_has_the_frames_size_and_rate(tmp_path, suffix):
    if suffix == ".webp" and not features.check("webp"):
        pytest.skip("this Pillow has no WebP")
    rng = np.random.default_rng(0)
    frames = [Image.fromarray(rng.integers(0, 255, (24, 36, 3), dtype=np.uint8)) for _ in range(5)]
    path = V.save_animation(frames, tmp_path / f"sub/out{suffix}", fps=25)
    assert [p.name for p in path.parent.iterdir()] == [f"out{suffix}"]  # the temp file is gone
    with Image.open(path) as im:
        assert im.n_frames == 5 and im.size == (36, 24)
        im.seek(1)
        im.load()  # WebP reports a frame's duration once it is loaded
        assert im.info.get("duration") == 40
    with pytest.raises(V.VideoError, match=r"\.gif or \.webp"):
        V.save_animation(frames, tmp_path / "out.mp4", fps=25)


def test_frame_indices_subsample_the_policy_rate():
    np.testing.assert_array_equal(V.frame_indices(51, 0.02, 25), np.arange(0, 51, 2))  # 1 s at 25 fps
    np.testing.assert_array_equal(V.frame_indices(51, 0.02, 50), np.arange(51))
    assert len(V.frame_indices(301, 0.02, 10)) == 61
    with pytest.raises(V.VideoError, match="--fps"):
        V.frame_indices(51, 0.02, 60)


def test_condition_is_the_papers_and_describe_names_it():
    cond = V.condition("heavy_load")
    assert cond.name == "payload_19kg" and float(cond.disturbance.payload_mass) == 19.0
    assert V.describe(cond.disturbance) == "19 kg payload"
    assert V.describe(V.condition("leg_torque").disturbance) == "FR leg torque [-10.3, 4.82, 5.88] Nm"
    assert V.condition("slow_motion").command == (0.2, 0.0, 0.0)
    assert V.describe(D.none()) == "no disturbance"


def test_settings_override_the_proposed_panel_only():
    """--k0/--gamma0 replace the experiment's RL2AC settings (the rest kept) and name themselves in
    the Proposed panel's title, not in the Baseline's (PD runs no RL2AC)."""
    cond = V.with_settings(V.condition("heavy_load"), kappa=None, lambda0=None, k0=200.0, gamma0=196.0)
    assert cond.settings == dict(kappa=1.2, lambda0=3.0, k0=200.0, gamma0=196.0)
    assert V.mode_title("proposed", cond, ["k0", "gamma0"]) == "Proposed (RL2AC), k0 200, Gamma0 196"
    assert V.mode_title("baseline", cond, ["k0", "gamma0"]) == "Baseline (PD)"
    assert V.mode_title("proposed", cond) == "Proposed (RL2AC)"


@pytest.mark.parametrize("argv, valid", [
    (["--experiment", "nope"], "heavy_load"),
    (["--experiment", "terrains"], "leg_torque"),  # terrain: not rendered
    (["--condition", "payload_3kg"], "payload_19kg"),
    (["--modes", "baseline", "bogus"], "proposed"),
    (["--fps", "100"], "--fps"),
    (["--out", "x.mp4"], ".gif"),
    (["--k0", "10", "--gamma0", "20"], "--gamma0 must be below --k0"),  # Eq. 14
    (["--kappa", "-1"], "--kappa must be"),
])
def test_bad_arguments_are_one_line_errors(capsys, argv, valid):
    assert V.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and valid in err


@pytest.mark.slow
def test_simulate_pairs_the_robots_in_the_sweeps_rollout():
    """Baseline and Proposed start as the same robot; the 19 kg payload is in the simulation."""
    from eval import policies

    policy, _ = policies.resolve("untrained")
    trajs = V.simulate(V.condition("heavy_load"), ("baseline", "proposed"), policy, seconds=0.04)
    for t in trajs.values():
        assert t["qpos"].shape == (3, 19) and t["vx"].shape == (3,) and t["alive"].shape == (3,)
        assert np.isfinite(t["qpos"]).all()
    np.testing.assert_array_equal(trajs["baseline"]["qpos"][0], trajs["proposed"]["qpos"][0])
    assert not np.array_equal(trajs["baseline"]["qpos"][1], trajs["baseline"]["qpos"][0])  # it moved
