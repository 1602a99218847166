"""Tests of the terrain (envs/a1/terrain.py) and its wiring in the env: CPU, 6 robots, one jitted step.

One env ("mixed", 2 levels, curriculum on) and one compiled reset + step serve every env test
(MJX compiles slowly on the CPU, PITFALLS.md); the rest are numpy / small jnp checks.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs.a1 import constants as c
from envs.a1 import model as a1_model
from envs.a1 import terrain as T
from envs.a1.env import A1Env, VmapEnv

QUIET = dict(randomize_actuator=False, obs_noise=0.0, init_joint_noise=0.0)
B = 6  # robots of every batch here (one compiled program)
STAIRS_X, STAIRS_Y = (0.3, 1.0), (-0.3, 0.3)  # the fixture's forward commands on stairs tiles


@pytest.fixture(scope="module")
def mixed():
    env = A1Env(terrain="mixed", terrain_levels=2, curriculum=True, curriculum_init_level=0,
                stairs_command_x=STAIRS_X, stairs_command_y=STAIRS_Y, **QUIET)
    venv = VmapEnv(env)
    reset = jax.jit(lambda k, tile, cmd: venv.reset(k, command=cmd, tile=tile))
    return env, reset, jax.jit(venv.step)


def _keys(seed=0):
    return jax.random.split(jax.random.PRNGKey(seed), B)


def _place(env, state, i, xy):
    """Robot i at world xy, yaw 0, lowest foot on the highest ground under its feet."""
    qpos = state.pipeline_state.qpos
    z = float(env._home_qpos[2] + jnp.max(env.ground_height(jnp.asarray(xy) + env.ground.home_feet)))
    qpos = qpos.at[i, 0:3].set(jnp.array([xy[0], xy[1], z])).at[i, 3:7].set(jnp.array([1.0, 0, 0, 0]))
    return state.replace(pipeline_state=state.pipeline_state.replace(qpos=qpos))


def _centre(env, tile):
    return np.asarray(env.terrain.centres()[tile[0], tile[1]])


# ---- the grid as data -----------------------------------------------------------------------


def test_stairs_step_height_is_fig9s_015_m_at_the_hardest_level():
    grid = T.make_grid("stairs", levels=3)
    for level, step in ((0, 0.05), (1, 0.10), (2, 0.15)):
        tile = grid.tile("stairs_up", level)
        cx, cy = grid.centres()[tile[0], tile[1]]
        # Along +x from the centre (tile face, away from the diagonals): a flat platform, then risers.
        xs = cx + np.arange(0.0, grid.tile_size / 2, grid.scale)
        h = grid.heights[int(round(cy / grid.scale)), np.round(xs / grid.scale).astype(int)]
        rises = np.diff(h)[np.abs(np.diff(h)) > 1e-6]
        np.testing.assert_allclose(rises, step, atol=1e-6)  # every step goes up by `step`
        assert rises.size == 8 and h[-1] == pytest.approx(0.0, abs=1e-6)  # 8 steps up to the edge
        run = np.diff(np.flatnonzero(np.abs(np.diff(h)) > 1e-6)) * grid.scale
        np.testing.assert_allclose(run, T.STEP_WIDTH, atol=1e-6)
    assert T.FIG9_STEP_HEIGHT == 0.15 and T.step_height(1.0) == pytest.approx(0.15)


def test_mixed_stairs_repeats_the_stairs_columns_and_counts_them_as_one_type():
    grid = T.make_grid("mixed_stairs", levels=2)
    assert grid.types.count("stairs_up") == 2 and grid.types.count("stairs_down") == 2
    assert set(grid.types) == set(T.KINDS["mixed"])
    n, nb = round(grid.tile_size / grid.scale), round(grid.border / grid.scale)

    def tile_heights(j):  # the hardest row's tile of column j
        return grid.heights[nb + j * n: nb + (j + 1) * n, nb + n: nb + 2 * n]

    up = [j for j, t in enumerate(grid.types) if t == "stairs_up"]
    np.testing.assert_array_equal(tile_heights(up[0]), tile_heights(up[1]))  # the same tile twice
    env = A1Env(terrain="mixed_stairs", terrain_levels=2, **QUIET)
    for j in up:  # either column is "stairs_up" in the per-type level metrics, and nothing else
        m = env._tile_metrics(jnp.array([1, j], jnp.int32))
        assert float(m["terrain_on/stairs_up"]) == 1.0 and float(m["terrain_level/stairs_up"]) == 1.0
        assert sum(float(m[f"terrain_on/{t}"]) for t in set(grid.types)) == 1.0


def test_fig22_series_names_roughness_and_friction_in_order():
    assert tuple(T.FIG22) == ("plane", "lawn", "sand", "mound", "cobbles", "shrubs")
    grid = T.make_grid("fig22", levels=1, tile_size=4.0)
    assert grid.types == tuple(T.FIG22)
    np.testing.assert_allclose(grid.friction[0], [r.friction for r in T.FIG22.values()])
    n, nb = int(round(4.0 / grid.scale)), int(round(grid.border / grid.scale))
    for j, rough in enumerate(T.FIG22.values()):
        tile = grid.heights[nb + j * n: nb + (j + 1) * n, nb: nb + n]
        assert np.abs(tile).max() <= rough.amplitude + 1e-6
        assert np.ptp(tile) >= 0.5 * rough.amplitude and (np.ptp(tile) > 0) == (rough.amplitude > 0)
    # The friction of a tile replaces every geom's sliding friction (Table II's sample too).
    mjx_model = mjx.put_model(T.mj_model(grid), impl="jax")
    sand = grid.tile("sand", 0)
    model = T.with_friction(mjx_model, jnp.asarray(grid.friction)[sand[0], sand[1]])
    np.testing.assert_allclose(np.asarray(model.geom_friction[:, 0]), T.FIG22["sand"].friction, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(model.geom_friction[:, 1:]), np.asarray(mjx_model.geom_friction[:, 1:]))
    keep = T.with_friction(mjx_model, jnp.float32(0.0))  # 0: the model's own friction
    np.testing.assert_array_equal(np.asarray(keep.geom_friction), np.asarray(mjx_model.geom_friction))


def test_env_samples_the_hfields_own_heights_and_flat_keeps_the_plane(mixed):
    env, reset, _ = mixed
    m = env.mj_model
    floor = env.ids.floor_geom
    assert m.nhfield == 1 and m.geom_type[floor] == 1 and m.geom_margin[floor] == 0  # mjGEOM_HFIELD, no margin
    assert np.all(m.geom_margin[env.ids.foot_geoms] == 0)
    ny, nx = env.terrain.heights.shape
    from_mjcf = m.geom_pos[floor, 2] + m.hfield_data.reshape(ny, nx) * m.hfield_size[0, 2]
    np.testing.assert_allclose(np.asarray(env.heights), from_mjcf, atol=1e-6)
    np.testing.assert_allclose(np.asarray(env.heights), env.terrain.heights, atol=1e-5)
    # Only the feet and the knees collide, with the floor: 4 MJX hfield contacts per sphere.
    assert env._data0._impl.contact.dist.shape == (32,)
    contact = reset(_keys(), jnp.zeros((B, 2), jnp.int32), jnp.zeros((B, 3))).pipeline_state._impl.contact  # reset's collision
    assert set(np.asarray(contact.geom).ravel()) == {floor, *env.ids.foot_geoms, *env.ids.knee_geoms}
    flat = A1Env()
    assert flat.mj_model.nhfield == 0 and flat._data0._impl.contact.dist.shape == (8,)
    assert float(jnp.abs(flat.height_scan(flat._home_qpos)).max()) == 0.0


def test_flat_and_tiled_ground_answer_the_same_questions(mixed):
    """envs/a1/ground.py: the env asks Flat and Tiled the same methods (so it has no flat-ground
    branches), and Flat answers with the plane: height 0, tile (0, 0), nothing to leave."""
    from envs.a1 import ground

    methods = lambda cls: {n for n, v in vars(cls).items() if callable(v) and not n.startswith("_")}  # noqa: E731
    assert methods(ground.Flat) == methods(ground.Tiled)
    env, _, _ = mixed
    assert isinstance(env.ground, ground.Tiled) and env.terrain is env.ground.grid
    flat = A1Env()
    assert isinstance(flat.ground, ground.Flat) and flat.terrain is None and flat.heights is None
    xy = jnp.ones((5, 3, 2))
    assert flat.ground_height(xy).shape == (5, 3) and float(jnp.abs(flat.ground_height(xy)).max()) == 0.0
    assert flat.ground.sample_tile(jax.random.PRNGKey(0), None).tolist() == [0, 0]
    off, from_spawn = flat.ground.left_tile(flat._home_qpos.at[0].set(100.0), jnp.zeros(2, jnp.int32), jnp.bool_(False))
    assert not bool(off) and from_spawn is None
    assert flat.ground.spawn(flat._home_qpos, jnp.zeros(2, jnp.int32), jnp.float32(1.0)) is flat._home_qpos
    with pytest.raises(ValueError, match="has no tiles"):
        flat.tile("stairs_up")


def test_sampled_height_is_the_simulated_surface(mixed):
    """terrain.sample against MuJoCo C's ray cast onto the same hfield, stair corners included."""
    env, _, _ = mixed
    m, d = env.mj_model, mujoco.MjData(env.mj_model)
    mujoco.mj_kinematics(m, d)
    rng = np.random.default_rng(0)
    ny, nx = env.terrain.heights.shape
    xy = rng.uniform(0, 1, (200, 2)) * np.array([nx, ny]) * env.terrain.scale  # anywhere on the grid
    # A 0.6 m square on a diagonal of the 0.15 m stair pyramid, where bilinear sampling errs by 37 mm.
    g = np.arange(0, 0.6, 0.0123)
    corner = env.terrain.centres()[tuple(env.tile("stairs_up", -1))] + 2.0 - 0.3
    xy = np.concatenate([xy, corner + np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)])
    top, geomid = 5.0, np.zeros(1, np.int32)
    ray = [top - mujoco.mj_ray(m, d, np.array([x, y, top]), np.array([0.0, 0, -1]), None, 1, -1, geomid) for x, y in xy]
    np.testing.assert_allclose(np.asarray(env.ground_height(jnp.asarray(xy, jnp.float32))), ray, atol=1e-4)


def test_height_scan_matches_a_crafted_tile(mixed):
    env, _, _ = mixed
    # The hardest slope_up tile: on its +x face height = -0.4 (L/2 - u), u the x offset from the
    # centre, so relative to the base h_k = 0.4 * (world x offset of scan point k).
    tile = env.tile("slope_up", -1)
    base = _centre(env, tile) + np.array([2.9, 0.1])
    yaw = 0.3
    qpos = env._home_qpos.at[0:2].set(jnp.asarray(base)).at[3:7].set(jnp.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]))
    scan = np.asarray(jax.jit(env.height_scan)(qpos))
    gx, gy = np.meshgrid(np.linspace(-0.8, 0.8, 17), np.linspace(-0.5, 0.5, 11), indexing="ij")
    expect = T.MAX_SLOPE * (gx * np.cos(yaw) - gy * np.sin(yaw)).ravel()
    assert scan.shape == (187,)
    np.testing.assert_allclose(scan, expect, atol=2e-5)
    ground = float(env.ground_height(jnp.asarray(base)))
    assert ground == pytest.approx(-T.MAX_SLOPE * (env.terrain.tile_size / 2 - 2.9), abs=1e-5)
    # A crafted heightfield: a plane z = 0.1 x - 0.2 y + 0.3 is reproduced exactly.
    xs, ys = np.meshgrid(np.arange(21) * 0.1, np.arange(11) * 0.1)
    heights = jnp.asarray(0.1 * xs - 0.2 * ys + 0.3, jnp.float32)
    pts = jnp.array([[0.37, 0.52], [1.91, 0.04], [1.0, 1.0]])
    np.testing.assert_allclose(np.asarray(T.sample(heights, 0.1, pts)), 0.1 * pts[:, 0] - 0.2 * pts[:, 1] + 0.3, atol=1e-6)


# ---- physics: robots dropped on every tile type ---------------------------------------------


def test_robots_dropped_on_each_terrain_come_to_rest_at_its_height(mixed):
    env, reset, step = mixed
    types = env.terrain.types  # rough, slope_up, slope_down, stairs_up, stairs_down
    tiles = np.stack([env.tile(t, -1) for t in types] + [env.tile("stairs_up", 0)])
    state = reset(_keys(), jnp.asarray(tiles), jnp.zeros((B, 3)))
    # Robot 5 across a riser of the 0.05 m stairs, facing up: front feet (0.168 m ahead of the
    # base) 0.08 m past the riser, rear feet (0.255 m behind) on the tread below. (Across 0.15 m
    # risers the open-loop standing pose tips over, in MuJoCo C too: that needs a policy.)
    state = _place(env, state, 5, _centre(env, tiles[5]) + np.array([1.952, 0.0]))
    spawn_ground = np.asarray(jax.vmap(env.ground_height)(state.pipeline_state.qpos[:, :2]))
    heights = []
    for _ in range(60):  # 1.2 s standing under PD at the default pose
        state = step(state, jnp.zeros((B, 12)))
        assert float(state.done.max()) == 0.0
        heights.append(np.asarray(state.pipeline_state.qpos[:, 2]))
    data = state.pipeline_state
    feet = np.asarray(data.geom_xpos[:, env.ids.foot_geoms])  # [B, 4, 3]
    foot_z = feet[..., 2] - c.FOOT_RADIUS - np.asarray(jax.vmap(env.ground_height)(jnp.asarray(feet[..., :2])))
    contact = np.asarray(jax.vmap(lambda d: a1_model.foot_contact(env.mjx_model, d, ids=env.ids))(data))
    np.testing.assert_array_equal(contact, 1.0)  # every foot on the ground (hfield = "floor")
    assert np.abs(foot_z).max() < 4e-3, foot_z  # resting on the sampled surface
    height = np.asarray(jax.vmap(env.base_height)(data.qpos))
    assert np.all((0.22 < height) & (height < 0.33)), height  # standing height above the terrain
    # The spawn ground differs per type (pit, hill, platforms), and each robot rests on its own.
    pe = env.terrain.tile_size / 2 - T.PLATFORM / 2
    np.testing.assert_allclose(spawn_ground[1:5], [-0.4 * pe, 0.4 * pe, -0.15 * 8, 0.15 * 8], atol=1e-5)
    treads = np.round(feet[5, :, 2] - c.FOOT_RADIUS - spawn_ground[5], 3)
    np.testing.assert_allclose(treads, [0.0, 0.0, -0.05, -0.05], atol=4e-3)  # front / rear treads
    # At rest in height (robot 5, tilted 7 deg under open-loop PD, creeps: its feet are checked above).
    assert np.ptp(np.stack(heights[-10:])[:, :5], axis=0).max() < 0.005
    np.testing.assert_allclose(np.asarray(data.qvel[:5, 2]), 0.0, atol=0.03)


def test_stairs_tiles_sample_forward_commands_at_reset_and_resample(mixed):
    """stairs_command_x / _y replace vx, vy's ranges on the stairs columns only, at reset and at
    the mid-episode resample (the policy is asked to climb forward there)."""
    env, _, step = mixed
    venv = VmapEnv(env)
    types = ("stairs_up", "stairs_down", "stairs_up", "rough", "slope_up", "slope_down")
    tiles = jnp.asarray(np.stack([env.tile(t, i % 2) for i, t in enumerate(types)]))
    stairs = np.array([t.startswith("stairs") for t in types])

    def in_stairs_range(cmd):  # [B, 3] -> [B]
        cmd = np.asarray(cmd)
        return ((STAIRS_X[0] <= cmd[:, 0]) & (cmd[:, 0] <= STAIRS_X[1])
                & (STAIRS_Y[0] <= cmd[:, 1]) & (cmd[:, 1] <= STAIRS_Y[1]))

    state = jax.jit(lambda k, t: venv.reset(k, tile=t))(_keys(3), tiles)  # sampled commands
    before = np.asarray(state.info["command"])
    assert in_stairs_range(before)[stairs].all() and not in_stairs_range(before)[~stairs].all()
    assert np.abs(before[~stairs, :2]).max() <= 1.0
    state = state.replace(info={**state.info, "step": jnp.full((B,), env.config.commands.resample_steps - 1, jnp.int32)})
    after = np.asarray(step(state, jnp.zeros((B, 12))).info["command"])
    assert np.all(after[:, 0] != before[:, 0])  # resampled
    assert in_stairs_range(after)[stairs].all() and not in_stairs_range(after)[~stairs].all()
    # Off the grid's stairs (flat, or no ranges given) the plain ranges hold; by hand:
    key = jax.random.PRNGKey(0)
    plain = jax.vmap(lambda k: A1Env(terrain="mixed", terrain_levels=2)._sample_command(k, tiles[0]))(
        jax.random.split(key, 64))
    assert float(plain[:, 0].min()) < 0.0  # stairs_command_x unset: vx from command_x's -1..1


# ---- off-tile respawn and the curriculum ----------------------------------------------------


def test_curriculum_promotes_a_long_walk_demotes_a_short_one_and_respawns(mixed):
    env, reset, step = mixed
    L = env.terrain.tile_size
    rough = env.tile("rough", 0)[1]
    tiles = np.array([[0, rough], [1, rough], [1, rough], [0, rough], [1, 1], [1, 3]], np.int32)
    cmd = jnp.tile(jnp.array([1.0, 0.0, 0.0]), (B, 1))
    state = reset(_keys(1), jnp.asarray(tiles), cmd)
    centres = env.terrain.centres()  # [levels, cols, 2]
    np.testing.assert_allclose(np.asarray(state.pipeline_state.qpos[:, :2]), centres[tiles[:, 0], tiles[:, 1]], atol=1e-5)
    # 0: walked off level 0 -> level 1; 2: walked off the hardest level -> a random level;
    # 1: fell (rolled upside down) 0.5 m from its spawn point with a 1 m/s command -> level 0.
    # 3-5: nothing happens.
    state = _place(env, state, 0, _centre(env, tiles[0]) + np.array([L / 2 + 0.1, 0.0]))
    state = _place(env, state, 2, _centre(env, tiles[2]) + np.array([0.0, -(L / 2 + 0.1)]))
    state = _place(env, state, 1, _centre(env, tiles[1]) + np.array([0.5, 0.0]))
    # (Not by lowering the trunk 0.2 m: that tripped the old default knee rule, now off; its base
    # height over the rough tile stays 0.13 m > fall_height.)
    qpos = state.pipeline_state.qpos.at[1, 3:7].set(jnp.array([np.cos(1.25), np.sin(1.25), 0.0, 0.0]))
    state = state.replace(pipeline_state=state.pipeline_state.replace(qpos=qpos))
    after = step(state, jnp.zeros((B, 12)))
    done, trunc = np.asarray(after.done), np.asarray(after.info["truncation"])
    off, fall = np.asarray(after.info["off_tile"]), np.asarray(after.metrics["fall"])
    np.testing.assert_array_equal(done, [1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(off, [1, 0, 1, 0, 0, 0])  # leaving the tile is a truncation,
    np.testing.assert_array_equal(trunc, [1, 0, 1, 0, 0, 0])  # not a fall
    np.testing.assert_array_equal(fall, [0, 1, 0, 0, 0, 0])
    new = np.asarray(after.info["tile"])
    assert new[0].tolist() == [1, rough] and new[1].tolist() == [0, rough]
    assert new[2, 1] == rough and 0 <= new[2, 0] < env.terrain.levels
    np.testing.assert_array_equal(new[3:], tiles[3:])
    for j, kind in enumerate(env.terrain.types):  # per-type level metrics: one-hot on the column
        on = np.asarray(after.metrics[f"terrain_on/{kind}"])[3:]
        np.testing.assert_array_equal(on, tiles[3:, 1] == j)
        np.testing.assert_array_equal(np.asarray(after.metrics[f"terrain_level/{kind}"])[3:], on * tiles[3:, 0])
    # Respawned at the centre of the new tile.
    np.testing.assert_allclose(np.asarray(after.pipeline_state.qpos[:3, :2]), centres[new[:3, 0], new[:3, 1]], atol=1e-5)
    assert int(after.info["step"][0]) == 0


def test_curriculum_rule_by_hand():
    rule = lambda level, dist, cmd: int(T.curriculum_level(  # noqa: E731
        jnp.int32(level), jnp.float32(dist), jnp.array([cmd, 0.0]), jax.random.PRNGKey(0),
        tile_size=8.0, episode_s=20.0, levels=10))
    assert rule(3, 4.5, 1.0) == 4  # past half a tile (4 m): up
    assert rule(3, 3.0, 1.0) == 2  # under 1 m/s * 20 s / 2 = 10 m: down
    assert rule(3, 3.0, 0.2) == 3  # 3 m >= 0.2 * 20 / 2 = 2 m: stays
    assert rule(0, 0.0, 1.0) == 0  # level 0 is the floor
    assert 0 <= rule(9, 5.0, 1.0) < 10  # past the hardest: a random level


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(terrain="moon"), "terrain"),
        (dict(terrain="rough", terrain_scale=0.03), r"terrain\.scale=0\.03: must divide"),
        (dict(terrain="rough", terrain_levels=0), r"terrain\.levels=0"),
        (dict(curriculum=True), "curriculum"),
        (dict(terrain="rough", stairs_command_x=(0.3, 1.0)), r"commands\.stairs_x.*stairs columns"),
        (dict(terrain="mixed", stairs_command_y=(0.3, -0.3)), r"commands\.stairs_y.*low <= high"),
    ],
)
def test_bad_terrain_config_is_a_one_line_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        A1Env(**kwargs)
    assert "\n" not in str(err.value)


def test_heading_commands_let_a_perfect_tracker_climb_the_curriculum():
    """studies/curriculum_commands: under yaw-rate commands a perfect tracker walks circles
    and is demoted in about a third of its episodes; heading commands walk it off its tile."""
    from studies import curriculum_commands as cc

    rng = np.random.default_rng(0)
    yaw_rate, heading = cc.episode("yaw_rate", 2000, rng), cc.episode("heading", 2000, rng)
    assert yaw_rate["demoted"] > 0.25 and heading["demoted"] < 0.06
    assert heading["promoted"] > 0.9 > yaw_rate["promoted"] + 0.2
