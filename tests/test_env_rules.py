"""The env's rules one by one (envs/a1/env.py): each fall rule alone, a kneeling robot, a fall on
the last step, every reward term recomputed by hand, Table I's weights, the knees above the ground
under random actions, the random initial step and bad overrides.

CPU, 8 robots, a few policy steps; one batched Table II program per env config, each jitted once
per module (the `envs` fixture): compiling MJX dominates the runtime.
"""

import numpy as np
import jax
import jax.numpy as jnp
import pytest
from mujoco import mjx
from rotations import rot as _rot

from envs.a1 import constants as c
from envs.a1 import model as a1_model
from envs.a1 import rewards
from envs.a1.env import A1Env, VmapEnv, training_env
from envs.a1.rewards import RewardConfig

KNEE_HEIGHT = 0.05  # m, the optional knee rule's threshold in the tests that switch it on
ALL_RULES = ("height", "tilt", "trunk_contact", "knee", "nonfinite")
DEFAULT_RULES = ("height", "tilt", "trunk_contact", "nonfinite")
DT = c.SIM_DT * c.N_SUBSTEPS
B = 8  # robots


# ---- numpy helpers (independent of the env's own code) --------------------------------------


def _quat(axis, angle):
    """(w, x, y, z) for a rotation of `angle` about the unit axis "x" | "y" | "z"."""
    q = np.zeros(4)
    q[0] = np.cos(angle / 2)
    q[1 + "xyz".index(axis)] = np.sin(angle / 2)
    return q


def _qpos(z, quat=(1.0, 0.0, 0.0, 0.0), hip=0.0, thigh=0.8, calf=-1.5):
    """qpos [19]: the trunk at height z, every leg at (hip, thigh, calf) (scalars or [4])."""
    q = np.zeros(19, np.float32)
    q[2], q[3:7] = z, quat
    legs = np.stack(np.broadcast_arrays(hip, thigh, calf), -1).reshape(-1, 3)
    q[7:19] = np.broadcast_to(legs, (4, 3)).reshape(-1)
    return q


# The URDF's trunk collision box, 0.267 x 0.194 x 0.114 m (legged_gym resources/robots/a1).
TRUNK_HALF = (0.267 / 2, 0.194 / 2, 0.114 / 2)


def _lowest_corner(z, pitch):
    """Lowest trunk-box corner height of a trunk at height z pitched nose-down by `pitch` (hand)."""
    hx, _, hz = TRUNK_HALF
    return z - hx * np.sin(pitch) - hz * np.cos(pitch)


def _robot(tree, i):
    return jax.tree_util.tree_map(lambda x: x[i], tree)


HOME = _qpos(c.HOME_HEIGHT, hip=c.Q_DEFAULT[0::3], thigh=c.Q_DEFAULT[1::3], calf=c.Q_DEFAULT[2::3])
# Kneeling: trunk level at 0.15 m (above fall_height), thighs so the knee spheres (r = 0.025 m,
# at the knee joints 0.2 m below the hips) rest on the floor, calves horizontal (feet 5 mm up).
KNEEL_Z = 0.15
KNEEL_THIGH = float(np.arccos((KNEEL_Z - c.KNEE_RADIUS) / 0.2))
KNEEL_CALF = float(-np.pi / 2 - KNEEL_THIGH)
KNEEL = _qpos(KNEEL_Z, thigh=KNEEL_THIGH, calf=KNEEL_CALF)
PITCH = 0.7  # rad, nose down: below tilt_limit = 1 rad


@pytest.fixture(scope="module")
def envs():
    """The jitted programs of the whole module, 8 robots with Table II model randomization.

    "env": auto_reset=False (evaluation), default reward (only_positive); "env_ar": the training
    setting (auto-reset, random initial step) with reward_only_positive=False, on the same
    randomized models; "knee_env": knee_height > 0 (termination only).
    """
    env = A1Env(auto_reset=False)
    env_ar = A1Env(reward_only_positive=False)
    knee_env = A1Env(auto_reset=False, knee_height=KNEE_HEIGHT)
    venv = training_env(env, B, jax.random.PRNGKey(5))
    venv_ar = VmapEnv(env_ar, venv.model, venv.in_axes)

    return dict(
        env=env, env_ar=env_ar, knee_env=knee_env, venv=venv, venv_ar=venv_ar,
        rules=jax.jit(jax.vmap(lambda d: (env.termination(d), knee_env.termination(d)))),
        reset=jax.jit(venv.reset), step=jax.jit(venv.step),
        reset_ar=jax.jit(venv_ar.reset), step_ar=jax.jit(venv_ar.step),
        # The model closed over, not an argument: an argument would make the data "committed" to
        # the device and the steps from it another jit cache entry (another 20 s MJX compile).
        forward=jax.jit(lambda data: jax.vmap(mjx.forward, in_axes=(venv.in_axes, 0))(venv.model, data)),
    )


def _keys(seed):
    return jax.random.split(jax.random.PRNGKey(seed), B)


# ---- termination, rule by rule ----------------------------------------------------------------


@pytest.fixture(scope="module")
def rules_of(envs):
    """qpos [19] -> (default env's rules, knee_height env's rules, the forward'd mjx.Data): the
    batch's jitted mjx.forward (every robot at qpos) and env.termination of robot 0."""
    base = envs["reset"](_keys(0))

    def call(qpos):
        q = jnp.broadcast_to(jnp.asarray(qpos, jnp.float32), (B, 19))
        data = envs["forward"](base.pipeline_state.replace(qpos=q))
        r, rk = _robot(envs["rules"](data), 0)
        as_bool = lambda d: {k: bool(v) for k, v in d.items()}  # noqa: E731
        return as_bool(r), as_bool(rk), _robot(data, 0)

    return call


# (rule that trips alone, qpos)
ALONE = {
    # trunk level at 0.10 m < fall_height 0.12, box bottom 0.043 m up, thighs back (knees at 0.106)
    "height": _qpos(0.10, thigh=1.6),
    # rolled 1.1 rad > tilt_limit 1 rad, 0.5 m up
    "tilt": _qpos(0.5, quat=_quat("x", 1.1)),
    # pitched 0.7 rad, the front-bottom corners 3 mm above the floor, thighs up (knees ~0.2 m up)
    "trunk_contact": _qpos(0.003 - _lowest_corner(0.0, PITCH), quat=_quat("y", PITCH), thigh=2.5),
    # level at 0.14 m, thighs at 60 deg: knee joints 0.04 m up (< KNEE_HEIGHT)
    "knee": _qpos(0.14, thigh=np.pi / 3),
    # a NaN in the FR calf angle (moves only the FR foot: the other rules see finite numbers)
    "nonfinite": HOME.copy(),
}
ALONE["nonfinite"][9] = np.nan


def test_rule_sets(envs, rules_of):
    env, knee_env = envs["env"], envs["knee_env"]
    assert env.termination_rules() == DEFAULT_RULES  # no knee rule by default (legged_gym)
    assert env.config.termination.knee_height == 0.0
    assert knee_env.termination_rules() == ALL_RULES
    r, rk, _ = rules_of(ALONE["height"])
    assert set(r) == set(DEFAULT_RULES) and set(rk) == set(ALL_RULES)  # the keys of termination()


def test_the_evaluation_counts_a_low_robot_as_up_and_a_robot_on_its_trunk_as_down(envs, rules_of):
    """eval.programs.eval_config (the sweeps' env): the height rule is off (EVAL_FALL_HEIGHT), so
    a trunk at 0.10 m ends a training episode but not an evaluated robot; trunk contact and tilt
    still end both; fall_height=0.12 in the overrides restores the training rule."""
    from eval import programs

    config = programs.eval_config("pd")
    assert config.termination.fall_height == programs.EVAL_FALL_HEIGHT == 0.0 and config.termination.tilt_limit == envs["env"].config.termination.tilt_limit
    assert programs.eval_config("pd", fall_height=0.12).termination.fall_height == 0.12
    eval_env = A1Env(config)
    assert eval_env.termination_rules() == tuple(r for r in DEFAULT_RULES if r != "height")
    for name, down_in_eval in (("height", False), ("tilt", True), ("trunk_contact", True)):
        trained, _, data = rules_of(ALONE[name])
        rules = {k: bool(v) for k, v in eval_env.termination(data).items()}
        assert trained[name] and any(rules.values()) == down_in_eval, (name, rules)


def test_standing_robot_trips_no_rule(rules_of):
    r, rk, _ = rules_of(HOME)
    assert not any(r.values()) and not any(rk.values()), (r, rk)


@pytest.mark.parametrize("rule", ALL_RULES)
def test_each_rule_trips_alone(rules_of, rule):
    r, rk, _ = rules_of(ALONE[rule])
    assert rk == {k: k == rule for k in ALL_RULES}, rk
    # The default env: the same, and the knee case trips nothing there (no knee rule).
    assert r == {k: k == rule for k in DEFAULT_RULES}, r


def test_nonfinite_trunk_height_trips_only_nonfinite(rules_of):
    q = HOME.copy()
    q[2] = np.nan
    _, rk, _ = rules_of(q)
    assert rk == {k: k == "nonfinite" for k in ALL_RULES}, rk


def test_trunk_contact_is_the_box_corner_within_5_mm(rules_of):
    """The rule is geometric: the pitched trunk's lowest corner (by hand) 3 mm up trips it, 8 mm
    up does not; a level trunk lying on the floor trips it (and height)."""
    pose = lambda gap: _qpos(gap - _lowest_corner(0.0, PITCH), quat=_quat("y", PITCH), thigh=2.5)  # noqa: E731
    assert rules_of(pose(0.003))[1]["trunk_contact"]
    _, rk, data = rules_of(pose(0.008))
    assert not any(rk.values()), rk
    corners = np.asarray(a1_model.trunk_corners(data))
    assert corners[:, 2].min() == pytest.approx(0.008, abs=1e-5)
    _, rk, _ = rules_of(_qpos(0.06))  # level, box bottom 3 mm above the floor (and too low)
    assert rk["trunk_contact"] and rk["height"]


def test_trunk_box_is_the_urdfs(envs):
    np.testing.assert_allclose(c.TRUNK_HALF_EXTENTS, TRUNK_HALF)
    np.testing.assert_allclose(envs["env"].mj_model.geom("trunk_visual").size, TRUNK_HALF)  # the MJCF's box


def test_knee_rule_threshold(rules_of):
    thigh = np.arccos((0.14 - 0.06) / 0.2)  # knees 0.06 m up: above KNEE_HEIGHT
    _, rk, data = rules_of(_qpos(0.14, thigh=thigh))
    assert not any(rk.values()), rk
    np.testing.assert_allclose(np.asarray(a1_model.knee_positions(data))[:, 2], 0.06, atol=1e-5)


def test_kneeling_robot_is_not_terminated(rules_of):
    r, rk, data = rules_of(KNEEL)
    knees = np.asarray(a1_model.knee_positions(data))
    np.testing.assert_allclose(knees[:, 2], c.KNEE_RADIUS, atol=1e-5)  # the knee spheres on the floor
    np.testing.assert_array_equal(np.asarray(a1_model.knee_contact(data)), 1.0)  # they collide
    np.testing.assert_array_equal(np.asarray(a1_model.foot_contact(None, data)), 0.0)
    assert not any(r.values()), r  # the default env (no knee rule): not a fall
    assert rk == {k: k == "knee" for k in ALL_RULES}, rk  # only the optional knee rule would end it


# ---- a fall on the last step ------------------------------------------------------------------


def test_fall_on_the_last_step_is_a_fall_not_a_truncation(envs):
    """Robots 0-3 fall (rolled upside down, 0.4 m up: tilt) on their episode's last step, 4-7
    just reach it: all done; only 4-7 are truncations. With and without auto-reset."""
    fell = np.arange(B) < 4
    for reset, step, env in ((envs["reset"], envs["step"], envs["env"]), (envs["reset_ar"], envs["step_ar"], envs["env_ar"])):
        state = reset(_keys(0))
        qpos = state.pipeline_state.qpos
        upside_down = qpos.at[:, 2].set(0.4).at[:, 3:7].set(jnp.asarray(_quat("x", 2.5), jnp.float32))
        qpos = jnp.where(fell[:, None], upside_down, qpos)
        last = jnp.full(B, env.config.episode_length - 1, jnp.int32)
        state = state.replace(pipeline_state=state.pipeline_state.replace(qpos=qpos), info={**state.info, "step": last})
        after = step(state, jnp.zeros((B, 12)))
        np.testing.assert_array_equal(np.asarray(after.done), 1.0)
        np.testing.assert_array_equal(np.asarray(after.info["truncation"]), (~fell).astype(np.float32))
        np.testing.assert_array_equal(np.asarray(after.metrics["fall"]), fell.astype(np.float32))
        np.testing.assert_array_equal(np.asarray(after.metrics["termination/tilt"]), fell.astype(np.float32))
        if env.config.auto_reset:  # every robot starts a new episode at step 0, standing
            np.testing.assert_array_equal(np.asarray(after.info["step"]), 0)
            np.testing.assert_allclose(np.asarray(after.pipeline_state.qpos[:, 2]), c.HOME_HEIGHT, atol=1e-4)
        else:
            np.testing.assert_array_equal(np.asarray(after.info["step"]), env.config.episode_length)


# ---- every reward term by hand ----------------------------------------------------------------


def _geom_ids(env, names):
    return np.array([env.mj_model.geom(n).id for n in names])


def _soft_limits():
    lo, hi = np.array([c.HIP_RANGE, c.THIGH_RANGE, c.CALF_RANGE] * 4).T
    mid, half = (lo + hi) / 2, (hi - lo) / 2 * 0.9  # legged_gym soft_dof_pos_limit 0.9
    return mid - half, mid + half


def _by_hand(env, prev, new, raw, raw1, raw2, book):
    """The 15 unweighted terms of one robot's step prev -> new, from the two states alone (numpy).

    raw, raw1, raw2: this step's clipped action and the two before; book: [feet air time [4],
    last contact [4]] before the step, updated in place (legged_gym's bookkeeping).
    """
    d, d0 = new.pipeline_state, prev.pipeline_state
    qpos, qvel = np.asarray(d.qpos, np.float64), np.asarray(d.qvel, np.float64)
    rot = _rot(qpos[3:7])
    v_body, w_body = rot.T @ qvel[0:3], qvel[3:6]  # free joint: world linear, body angular velocity
    gravity = rot.T @ np.array([0.0, 0.0, -1.0])
    qd, qd0 = qvel[6:18], np.asarray(d0.qvel, np.float64)[6:18]
    tau = np.asarray(new.info["tau_meas"], np.float64)  # the delivered torque of the last substep
    cmd = np.asarray(prev.info["command"], np.float64)
    feet_ids, knee_ids = _geom_ids(env, c.FOOT_GEOMS), _geom_ids(env, c.KNEE_GEOMS)
    feet = np.asarray(d.geom_xpos, np.float64)[feet_ids]
    feet0 = np.asarray(d0.geom_xpos, np.float64)[feet_ids]
    knee_z = np.asarray(d.geom_xpos, np.float64)[knee_ids, 2]
    foot_z = feet[:, 2] - c.FOOT_RADIUS  # flat floor at 0: the sphere's lowest point
    foot_v = np.linalg.norm((feet[:, :2] - feet0[:, :2]) / DT, axis=-1)
    contact = (foot_z < 1e-3).astype(np.float64)  # sphere-plane distance below 1 mm
    knee_contact = (knee_z - c.KNEE_RADIUS < 1e-3).astype(np.float64)
    # legged_gym's feet air time: contact_filt = contact | last_contact; a foot that was in the
    # air (t_air > 0) and touches down earns t_air + dt - 0.5 s, when |cmd_xy| > 0.1.
    air, last_contact = book
    filt = np.maximum(contact, last_contact)
    first = (air > 0) * filt
    feet_air_time = np.sum((air + DT - 0.5) * first) * (np.linalg.norm(cmd[:2]) > 0.1)
    book[0], book[1] = (air + DT) * (1 - filt), contact
    lo, hi = _soft_limits()
    q = qpos[7:19]
    return {
        "tracking_lin_vel": np.exp(-np.sum((v_body[:2] - cmd[:2]) ** 2) / 0.25),
        "tracking_ang_vel": np.exp(-((w_body[2] - cmd[2]) ** 2) / 0.25),
        "lin_vel_z": v_body[2] ** 2,
        "ang_vel_xy": np.sum(w_body[:2] ** 2),
        "orientation": np.sum(gravity[:2] ** 2),
        "dof_acc": np.sum(((qd - qd0) / DT) ** 2),
        "joint_power": np.sum(np.abs(tau * qd)),
        "base_height": (qpos[2] - 0.30) ** 2,
        "foot_clearance": np.sum((0.08 - foot_z) ** 2 * foot_v),
        "action_rate": np.sum((raw - raw1) ** 2),
        "action_smoothness": np.sum((raw - 2 * raw1 + raw2) ** 2),
        "power_distribution": np.var(tau * qd),
        "feet_air_time": feet_air_time,
        "collision": np.sum(knee_contact),
        "dof_pos_limits": np.sum(np.maximum(lo - q, 0) + np.maximum(q - hi, 0)),
    }


# One robot each: initial pose, fixed command, seeded air-time bookkeeping, action noise; "big":
# actions past the +-10 clip (the FR hip driven into its joint limit); "hold": actions target
# the initial pose.
SCENARIOS = [
    # standing, walking command, two feet in the air for 0.6 / 0.2 s as far as the books know
    dict(name="stand", qpos=HOME, command=(0.5, 0.1, 0.2), air=(0.6, 0.2, 0.3, 0.45), last_contact=(0, 0, 0, 0), std=0.5, big=True),
    # kneeling (knees on the floor, FL hip past its soft limit), holding it; |cmd_xy| < 0.1: no air-time reward
    dict(name="kneel", qpos=_qpos(KNEEL_Z, hip=(0.0, 0.76, 0.0, 0.0), thigh=KNEEL_THIGH, calf=KNEEL_CALF),
         command=(0.05, 0.05, 0.3), air=(0.3, 0.3, 0.3, 0.3), last_contact=(0, 0, 0, 0), std=0.2, hold=True),
    # standing still with a zero command and small actions: a positive total
    dict(name="calm", qpos=HOME, command=(0.0, 0.0, 0.0), air=(0.0, 0.0, 0.0, 0.0), last_contact=(1, 1, 1, 1), std=0.05),
    dict(name="stand2", qpos=HOME, command=(-0.3, 0.0, -0.4), air=(0.0, 0.7, 0.0, 0.1), last_contact=(1, 0, 1, 0), std=0.5),
    dict(name="kneel2", qpos=KNEEL, command=(0.8, 0.0, 0.0), air=(0.1, 0.0, 0.5, 0.0), last_contact=(0, 1, 0, 1), std=0.3, hold=True),
    dict(name="crouch", qpos=_qpos(0.2, thigh=1.2, calf=-2.4), command=(0.2, 0.2, 0.0), air=(0.0,) * 4, last_contact=(1,) * 4, std=0.5),
    dict(name="calm2", qpos=HOME, command=(0.0, 0.0, 0.0), air=(0.0,) * 4, last_contact=(1,) * 4, std=0.02),
    dict(name="big2", qpos=HOME, command=(1.0, -0.3, 0.5), air=(0.2,) * 4, last_contact=(0,) * 4, std=1.0, big=True),
]


@pytest.fixture(scope="module")
def reward_runs(envs):
    """8 robots (SCENARIOS) from forward'd initial states with seeded books and an action history,
    3 steps with different actions each, in "env" and (same inputs) "env_ar".

    Returns (states [4] (batched), raws [5] [B, 12] (a_{-2}, a_{-1}, the 3 clipped actions), signed [3])."""
    env = envs["env"]
    cmd = jnp.asarray([s["command"] for s in SCENARIOS], jnp.float32)
    base = envs["reset"](_keys(1), command=cmd)
    q = jnp.asarray(np.stack([s["qpos"] for s in SCENARIOS]))
    q = q.at[:, 3:7].set(base.pipeline_state.qpos[:, 3:7])  # keep the reset's random yaw
    data = envs["forward"](base.pipeline_state.replace(qpos=q))
    rng = np.random.default_rng(0)
    hist = [rng.normal(0, 0.5, (B, 12)).astype(np.float32) for _ in range(2)]  # a_{-2}, a_{-1}
    info = dict(base.info, last_last_act=jnp.asarray(hist[0]), last_act=jnp.asarray(hist[1]),
                last_qd=data.qvel[:, 6:18], foot_xy=data.geom_xpos[:, _geom_ids(env, c.FOOT_GEOMS), :2],
                feet_air_time=jnp.asarray([s["air"] for s in SCENARIOS], jnp.float32),
                last_contact=jnp.asarray([s["last_contact"] for s in SCENARIOS], jnp.float32))
    states, signed, raws = [base.replace(pipeline_state=data, info=info)], [], list(hist)
    for t in range(3):
        a = np.zeros((B, 12), np.float32)
        for i, s in enumerate(SCENARIOS):
            mean = (s["qpos"][7:19] - c.Q_DEFAULT) / c.ACTION_SCALE if s.get("hold") else 0.0
            a[i] = mean + rng.normal(0, s["std"], 12)
            if s.get("big") and t == 0:
                a[i, 0], a[i, 5] = 12.0, -15.0
            if s.get("big") and t == 1:
                a[i, 0], a[i, 11] = 11.0, 10.5
        signed.append(envs["step_ar"](states[-1], jnp.asarray(a)))
        states.append(envs["step"](states[-1], jnp.asarray(a)))
        raws.append(np.clip(a, -10.0, 10.0))
    return states, raws, signed


def test_every_reward_term_by_hand_over_three_steps(envs, reward_runs):
    env = envs["env"]
    assert env.dt == pytest.approx(DT)
    weights = env.config.reward.weights()
    assert set(weights) == set(rewards.TERMS) and len(rewards.TERMS) == 15
    states, raws, _ = reward_runs
    seen = {k: 0.0 for k in rewards.TERMS}
    for i, s in enumerate(SCENARIOS):
        book = [np.asarray(s["air"], np.float64), np.asarray(s["last_contact"], np.float64)]
        for t in range(1, 4):
            prev, new = _robot(states[t - 1], i), _robot(states[t], i)
            raw, raw1, raw2 = raws[t + 1][i], raws[t][i], raws[t - 1][i]
            where = f"{s['name']} step {t}"
            expect = _by_hand(env, prev, new, raw, raw1, raw2, book)
            assert set(expect) == set(rewards.TERMS)
            for k, v in expect.items():
                got = float(new.metrics[f"reward/{k}"])
                np.testing.assert_allclose(got, weights[k] * v * DT, rtol=2e-4, atol=1e-9, err_msg=f"{where}: {k}")
                seen[k] = max(seen[k], abs(v))
            # The books the next step reads.
            np.testing.assert_allclose(np.asarray(new.info["feet_air_time"]), book[0], atol=1e-6, err_msg=where)
            np.testing.assert_array_equal(np.asarray(new.info["last_contact"]), book[1], err_msg=where)
            np.testing.assert_allclose(np.asarray(new.info["last_act"]), raw, err_msg=where)
            np.testing.assert_allclose(np.asarray(new.info["last_last_act"]), raw1, err_msg=where)
            np.testing.assert_allclose(np.asarray(new.info["last_qd"]), np.asarray(new.pipeline_state.qvel[6:18]), err_msg=where)
            feet = np.asarray(new.pipeline_state.geom_xpos)[_geom_ids(env, c.FOOT_GEOMS), :2]
            np.testing.assert_allclose(np.asarray(new.info["foot_xy"]), feet, err_msg=where)
    # Every term was exercised (non-zero somewhere), so none of the comparisons above is vacuous.
    assert all(v > 0 for v in seen.values()), seen


def test_action_smoothness_uses_the_two_previous_actions(envs, reward_runs):
    """a_t - 2 a_{t-1} + a_{t-2}: differs from what last_act passed twice would give (a_t - a_{t-1})."""
    w = envs["env"].config.reward.action_smoothness * DT
    states, raws, _ = reward_runs
    for t in range(1, 4):
        raw, raw1, raw2 = raws[t + 1], raws[t], raws[t - 1]
        got = np.asarray(states[t].metrics["reward/action_smoothness"]) / w
        np.testing.assert_allclose(got, np.sum((raw - 2 * raw1 + raw2) ** 2, -1), rtol=1e-4)
        assert np.all(np.abs(got - np.sum((raw - raw1) ** 2, -1)) > 1e-2 * got)


def test_total_is_clipped_at_zero_only_with_only_positive(reward_runs):
    states, _, signed = reward_runs
    sums = []
    for t, (new, new_signed) in enumerate(zip(states[1:], signed)):
        s = sum(np.asarray(new.metrics[f"reward/{k}"], np.float64) for k in rewards.TERMS)  # [B]
        sums.append(s)
        np.testing.assert_allclose(np.asarray(new.reward), np.maximum(s, 0.0), rtol=1e-5, atol=1e-7)
        # reward_only_positive=False (in the training env): the same terms (same physics, in another
        # compiled program, which rounds its own way: a step's contacts amplify that to ~1e-4 in a
        # term), the plain sum of its own terms
        np.testing.assert_array_equal(np.asarray(new_signed.done), 0.0)  # no auto-reset in between
        for k in rewards.TERMS:
            np.testing.assert_allclose(np.asarray(new_signed.metrics[f"reward/{k}"]), np.asarray(new.metrics[f"reward/{k}"]),
                                       rtol=1e-3, atol=1e-6, err_msg=f"step {t + 1}: {k}")
        s_signed = sum(np.asarray(new_signed.metrics[f"reward/{k}"], np.float64) for k in rewards.TERMS)
        np.testing.assert_allclose(np.asarray(new_signed.reward), s_signed, rtol=1e-5, atol=1e-7)
    sums = np.concatenate(sums)
    assert sums.min() < 0 < sums.max(), sums  # both sides of the clip were seen


def test_kneeling_start_is_not_done_but_its_knee_contacts_cost(reward_runs):
    states, _, _ = reward_runs
    i = [s["name"] for s in SCENARIOS].index("kneel2")
    first = _robot(states[1], i)
    assert float(first.done) == 0.0  # knees on the floor, trunk up: no rule trips
    assert float(first.metrics["reward/collision"]) < 0  # but the knee contacts are penalized


def test_reset_foot_xy_is_where_the_feet_are(envs):
    state = envs["reset"](_keys(3))
    data = envs["forward"](state.pipeline_state)  # the reset pose's true kinematics
    feet = np.asarray(data.geom_xpos)[:, _geom_ids(envs["env"], c.FOOT_GEOMS), :2]
    np.testing.assert_allclose(np.asarray(state.info["foot_xy"]), feet, atol=1e-3)


def test_reset_contacts_are_the_reset_poses(envs):
    """The first substep's stance gating reads the contacts of the pose the episode starts in,
    not those of the env's template data (a straight-legged pose with every foot down)."""
    state = envs["reset"](_keys(4))
    data = envs["forward"](state.pipeline_state)
    np.testing.assert_allclose(np.asarray(state.pipeline_state._impl.contact.dist),
                               np.asarray(data._impl.contact.dist), atol=1e-5)

def test_init_base_vel_draws_the_base_twist(envs):
    """EnvConfig.init_base_vel: reset's base twist uniform in +-init_base_vel (legged_gym's
    0.5); the default (0) starts at rest."""
    rest = np.asarray(envs["reset"](_keys(3)).pipeline_state.qvel)
    assert np.all(rest == 0.0)
    env = A1Env(auto_reset=False, init_base_vel=0.5)
    qvel = np.asarray(jax.jit(jax.vmap(env.reset))(_keys(3)).pipeline_state.qvel)  # [B, 18]
    assert np.all(np.abs(qvel[:, :6]) <= 0.5) and np.all(qvel[:, 6:] == 0.0)
    assert np.std(qvel[:, :6]) > 0.1  # drawn, per robot and per component
    assert np.unique(qvel[:, 0]).size == B
    with pytest.raises(ValueError, match="init_base_vel"):
        A1Env(init_base_vel=-1.0)


# ---- Table I ----------------------------------------------------------------------------------


TABLE_I = {  # the paper's Table I
    "tracking_lin_vel": 1.0,
    "tracking_ang_vel": 0.5,
    "lin_vel_z": -2.0,
    "ang_vel_xy": -0.05,
    "orientation": -0.2,
    "dof_acc": -2.5e-7,
    "joint_power": -2e-5,
    "base_height": -1.0,
    "foot_clearance": -0.01,
    "action_rate": -0.01,
    "action_smoothness": -0.01,
    "power_distribution": -1e-5,
}


def test_table_i_weights_pinned():
    assert rewards.WEIGHTS == TABLE_I
    assert list(rewards.WEIGHTS) == list(TABLE_I)
    assert rewards.TRACKING_SIGMA == 0.25
    # legged_gym's additions (its A1 config): on by default, apart from Table I.
    assert rewards.EXTRA_WEIGHTS == {"feet_air_time": 1.0, "collision": -1.0, "dof_pos_limits": -10.0}
    assert rewards.TERMS == tuple(TABLE_I) + ("feet_air_time", "collision", "dof_pos_limits")
    default = RewardConfig()
    assert default.weights() == {**TABLE_I, **rewards.EXTRA_WEIGHTS} and default.only_positive
    table_i = RewardConfig.table_i()
    assert table_i.weights() == {**TABLE_I, "feet_air_time": 0.0, "collision": 0.0, "dof_pos_limits": 0.0}
    assert table_i.only_positive is False


def test_reward_overrides_set_the_weights(envs):
    assert envs["env"].config.reward == RewardConfig()
    cfg = envs["env_ar"].config.reward  # A1Env(reward_only_positive=False)
    assert cfg == RewardConfig(only_positive=False)


@pytest.mark.parametrize("kwargs", [dict(reward_nonsense=1.0), dict(nonsense=1)])
def test_unknown_override_is_a_one_line_value_error(kwargs):
    (key,) = kwargs
    with pytest.raises(ValueError, match="unknown config field") as err:
        A1Env(**kwargs)
    assert "\n" not in str(err.value) and key in str(err.value)


def test_tracking_sigma_sets_both_tracking_kernels(envs, reward_runs):
    """reward_tracking_sigma=0.1: on the same robots, both tracking terms are the default's
    exp(-e^2 / 0.25) raised to 0.25 / 0.1 (= exp(-e^2 / 0.1)); every other term is unchanged."""
    env, tight = envs["env"], A1Env(auto_reset=False, reward_tracking_sigma=0.1)
    assert tight.config.reward.tracking_sigma == 0.1 and env.config.reward.tracking_sigma == 0.25
    states, raws, _ = reward_runs
    checked = 0
    for i in range(B):
        prev, new = _robot(states[0], i), _robot(states[1], i)
        data, info = new.pipeline_state, prev.info
        feet = data.geom_xpos[_geom_ids(env, c.FOOT_GEOMS)]
        args = (data, info, jnp.asarray(raws[2][i]), data.qfrc_actuator[6:18], feet,
                info["feet_air_time"], jnp.zeros(4, bool))
        base, got = env.reward_terms(*args), tight.reward_terms(*args)
        for k in rewards.TERMS:
            want = float(base[k]) ** 2.5 if k.startswith("tracking") else float(base[k])
            np.testing.assert_allclose(float(got[k]), want, rtol=1e-4, atol=1e-12, err_msg=f"robot {i}: {k}")
        checked += sum(0.01 < float(base[k]) < 0.99 for k in ("tracking_lin_vel", "tracking_ang_vel"))
    assert checked >= 4  # kernels away from 0 and 1, where the power would not show


def test_bad_tracking_sigma_is_a_one_line_error():
    with pytest.raises(ValueError, match="tracking_sigma must be > 0") as err:
        A1Env(reward_tracking_sigma=0.0)
    assert "\n" not in str(err.value)


# ---- random actions: the knees stay above the ground ------------------------------------------


N_STEPS = 50


def _rollout(envs, state, actions):
    """N_STEPS policy steps of the Table II batch from `state`; actions(k) -> [B, 12] raw actions.
    Returns (final state, knee joint heights [N_STEPS, B, 4], done [N_STEPS, B])."""
    calves = envs["env"].ids.calf_bodies
    knee_z, done = [], []
    for k in jax.random.split(jax.random.PRNGKey(7), N_STEPS):
        state = envs["step"](state, actions(k))
        knee_z.append(np.asarray(state.pipeline_state.xpos[:, calves, 2]))  # [B, 4]: the knee joints
        done.append(np.asarray(state.done))
    return state, np.stack(knee_z), np.stack(done)


# Kneeling with the calves folded to their soft limit: the feet lift (4 cm above the knees), the
# knees carry the robot. With feet-only contacts the knees sank through the floor here.
FOLD = _qpos(KNEEL_Z, thigh=KNEEL_THIGH, calf=-2.6)


@pytest.fixture(scope="module")
def random_rollout(envs):
    """8 Table II robots, normal(0, 0.5) raw actions for 50 policy steps, no auto-reset."""
    return _rollout(envs, envs["reset"](_keys(6)), lambda k: 0.5 * jax.random.normal(k, (B, 12)))


@pytest.fixture(scope="module")
def folded_rollout(envs):
    """The same from FOLD, actions around FOLD's targets (std 0.5)."""
    base = envs["reset"](_keys(8))
    q = jnp.broadcast_to(jnp.asarray(FOLD), (B, 19)).at[:, 3:7].set(base.pipeline_state.qpos[:, 3:7])
    state = base.replace(pipeline_state=envs["forward"](base.pipeline_state.replace(qpos=q)))
    hold = jnp.asarray((FOLD[7:19] - c.Q_DEFAULT) / c.ACTION_SCALE, jnp.float32)
    return _rollout(envs, state, lambda k: hold + 0.5 * jax.random.normal(k, (B, 12)))


def test_knees_stay_above_the_ground_under_random_actions(random_rollout):
    state, knee_z, done = random_rollout
    assert knee_z.shape == (N_STEPS, B, 4)
    np.testing.assert_allclose(  # the xpos read is model.knee_positions
        np.asarray(jax.vmap(a1_model.knee_positions)(state.pipeline_state))[..., 2], knee_z[-1], atol=1e-6)
    assert np.all(np.isfinite(knee_z))
    assert knee_z.min() > -0.01, (knee_z.min(), np.unravel_index(knee_z.argmin(), knee_z.shape), done.sum(0))


def test_knees_carrying_the_robot_stay_above_the_ground(folded_rollout):
    _, knee_z, done = folded_rollout
    assert np.all(np.isfinite(knee_z))
    assert knee_z[0].max() < 0.05  # they do carry it
    assert knee_z.min() > -0.01, (knee_z.min(), np.unravel_index(knee_z.argmin(), knee_z.shape), done.sum(0))


# ---- the random initial step ------------------------------------------------------------------


def test_random_initial_step_with_auto_reset_only(envs):
    env_ar, env = envs["env_ar"], envs["env"]
    assert env_ar.config.auto_reset and env_ar.config.random_initial_step
    steps = np.asarray(envs["reset_ar"](_keys(11)).info["step"])
    assert steps.dtype == np.int32 and steps.min() >= 0 and steps.max() < env_ar.config.episode_length
    assert np.unique(steps).size >= 6, steps  # spread over the episode, not all the same
    assert not env.config.auto_reset and env.config.random_initial_step
    np.testing.assert_array_equal(np.asarray(envs["reset"](_keys(11)).info["step"]), 0)  # auto_reset=False


def test_solver_iterations_reach_the_mjx_model():
    """EnvConfig.sim.solver_iterations / ls_iterations set the contact solve MJX runs (static fields)."""
    env = A1Env(solver_iterations=3, ls_iterations=7, impratio=10.0)
    assert (env.mjx_model.opt.iterations, env.mjx_model.opt.ls_iterations) == (3, 7)
    assert float(env.mjx_model.opt.impratio) == 10.0
    default = A1Env().mjx_model.opt
    assert (default.iterations, float(default.impratio)) == (3, 100.0)  # the XML's
    with pytest.raises(ValueError, match="solver_iterations=0: must be a positive integer"):
        A1Env(solver_iterations=0)
    with pytest.raises(ValueError, match="impratio=0.0: must be > 0"):
        A1Env(impratio=0.0)


def test_sim_dt_sets_physics_law_and_policy_steps():
    """legged_gym's 5 ms x 4 training setting: MJX's timestep, the law's dt and env.dt follow."""
    env = A1Env(law="rl2ac", sim_dt=0.005, n_substeps=4)
    assert float(env.mjx_model.opt.timestep) == pytest.approx(0.005)
    assert float(env.ctrl_params.dt) == pytest.approx(0.005) and env.dt == pytest.approx(0.02)
    default = A1Env(law="integral")
    assert float(default.mjx_model.opt.timestep) == pytest.approx(0.001)
    assert float(default.ctrl_params.dt) == pytest.approx(0.001)
    assert A1Env(sim_dt=0.005, n_substeps=2).dt == pytest.approx(0.01)
    with pytest.raises(ValueError, match=r"EnvConfig\.sim\.dt=0\.0: must be > 0"):
        A1Env(sim_dt=0.0)
    with pytest.raises(ValueError, match=r"ctrl_params.dt=0.001 differs from EnvConfig.sim.dt=0.005"):
        A1Env(law="rl2ac", sim_dt=0.005, n_substeps=4, ctrl_params=A1Env(law="rl2ac").ctrl_params)


def test_command_ranges_from_the_command_line():
    """`--env-kwargs command_x -1,1` reaches EnvConfig as a (low, high) tuple; bad text says why."""
    env = A1Env(command_x="-0.7,0.9", command_yaw="-0.4 0.6")
    assert env.config.commands.x == (-0.7, 0.9) and env.config.commands.yaw == (-0.4, 0.6)
    with pytest.raises(ValueError, match="commands.x='a,b' must be numbers"):
        A1Env(command_x="a,b")
    with pytest.raises(ValueError, match="low <= high"):
        A1Env(command_x="1,-1")
