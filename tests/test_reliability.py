"""Tests that catch what the other tests miss: each one fails under a small
deliberate change of the source that passed every other test.

- the body-frame rotation: obs["velocity"] is the velocimeter's reading for a yawed, pitched,
  moving robot;
- stance gating and the adapt flag: a robot in the air and a lifted leg keep K̂ ≡ 0, stance legs
  adapt, and RL2AC with adapt = 0 is bit-equal to law="pd";
- the auto-reset keeps the disturbance, the fixed command and the controller settings, and draws
  the actuator factors again;
- the sweeps: Original robots carry no disturbance, Baseline K̂ ≡ 0, Proposed K̂ ≠ 0;
- resume: all four TrainingState fields come back, and two resumes write identical checkpoints;
- the observation normaliser's statistics after an update are the batch's;
- obs["state"] recomputed from qpos / qvel (exact without noise, within the noise bounds with);
- actuator.deliver, pushes and measured_torque_includes_external against hand computation.

CPU, 8 robots, 10 policy steps. Two MJX programs serve every env test: the sweeps' own RL2AC
rollout (eval/sweeps.py, driven by a policy whose output is constant) and the same kind of
rollout of a PD env with auto-reset, from the same initial states; both are built once for the
module (MJX compiles slowly on the CPU), and the sweep test reuses the first.
"""

import shutil

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from constant_policy import constant_policy as _constant_policy
from fake_env import FakeA1Env
from rotations import rot as _rot

import train.__main__ as train_cli
from envs.a1 import actuator
from envs.a1 import constants as c
from envs.a1 import disturbance as D
from envs.a1 import model as a1_model
from envs.a1 import randomize
from envs.a1.env import A1Env, VmapEnv
from eval import batch as batch_lib
from eval import policies, programs, sweeps
from eval.rollout import make_rollout
from rl2ac_jax import checkpoint_io
from rl2ac_jax import controller as C
from train import checkpoint, loop, rollout, update
from train.config import PPOConfig, TrainConfig
from train.state import NORMALIZED_KEYS, STD_EPS

# ---- numpy helpers (independent of the env's code) -------------------------------------------


def _qmul(a, b):
    """Hamilton product of (w, x, y, z) quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def _tree_equal(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    return all(np.asarray(x).dtype == np.asarray(y).dtype and np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(la, lb))


def _robot(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


# ---- the env batch --------------------------------------------------------------------------
#
# Eight robots, in the sweeps' own RL2AC program (eval/sweeps.py: reset + rollout, driven by a
# policy whose output is constant) and in a PD env with auto-reset stepping the same actions
# from the same initial states.

B = 8
AIR, BASE_T, PROP_T, BASE_S, PROP_S, BASE_P, PROP_P, AIR0 = range(B)
AIRS = (AIR, AIR0)  # 1 m up, turned, moving and spinning: no foot touches the ground
BASES = (BASE_T, BASE_S, BASE_P)  # adapt = 0 (Baseline)
PROPS = (PROP_T, PROP_S, PROP_P)  # adapt = 1 (Proposed)
# AIR: yawed 2 rad and pitched 0.4 rad; AIR0: yawed -1 rad and rolled 0.5 rad.
AIR_QUAT = {AIR: _qmul([np.cos(1.0), 0, 0, np.sin(1.0)], [np.cos(0.2), 0, np.sin(0.2), 0]),
            AIR0: _qmul([np.cos(-0.5), 0, 0, np.sin(-0.5)], [np.cos(0.25), np.sin(0.25), 0, 0])}
AIR_QVEL = {AIR: np.array([1.0, -0.5, 0.3, 0.5, -0.3, 0.8]),  # world linear, body angular velocity
            AIR0: np.array([-0.4, 0.9, -0.2, -0.6, 0.2, -0.5])}
TORQUE = D.leg_torque("RL").replace(payload_mass=jnp.float32(3.0))  # on a stance leg, + 3 kg
DISTS = D.stack([D.push((20.0, -10.0, 0.0)), TORQUE, TORQUE, D.sim_to_real(), D.sim_to_real(),
                 D.payload(5.0), D.payload(5.0), D.none()])
ADAPT = np.array([1, 0, 1, 0, 1, 0, 1, 0], np.float32)
COMMANDS = np.array([[0.3, 0.1, 0.2], [-0.2, 0.0, 0.1], [0.5, -0.1, -0.3], [0.0, 0.2, 0.0],
                     [0.1, 0.0, 0.0], [0.4, 0.3, 0.5], [-0.5, -0.2, -0.1], [0.2, 0.0, 0.4]], np.float32)
KAPPA = np.arange(1.0, B + 1, dtype=np.float32)  # per robot
SECONDS = 0.2
STEPS = 10  # policy steps of 0.2 s: the sweep programs' length
EPISODE = STEPS + 1  # the PD env's episode_length: its episode ends on step 11
STEPS_AR = EPISODE + 1  # one step into the next episode

# The action of every robot: the standing pose with the FR calf folded (the FR foot ~0.2 m up);
# q_r 0.1 rad (plus noise) off the targets, so phi = a - q_r != 0 on every joint.
FOLDED_CALF = -2.6
RAW = np.zeros(12, np.float32)
RAW[2] = (FOLDED_CALF - c.Q_DEFAULT[2]) / c.ACTION_SCALE
Q_R = (c.ACTION_SCALE * RAW - 0.1 + 0.03 * np.random.default_rng(0).standard_normal(12)).astype(np.float32)
NOISE_SCALE = np.concatenate([np.full(3, 0.2 * 0.25), np.full(3, 0.05), np.zeros(3), np.full(12, 0.01),
                              np.full(12, 1.5 * 0.05), np.zeros(12)])  # legged_gym's, per entry of o_t


@pytest.fixture(scope="module")
def runs():
    """The sweep program's RL2AC rollout (obs noise on, measured torque without the external
    torque) and the PD auto-reset env's steps (no obs noise, measured_torque_includes_external,
    per-robot kappa), from the same initial states with the same actions."""
    config = programs.eval_config()
    env = programs.env(config)
    ar = A1Env(law="pd", episode_length=EPISODE, random_initial_step=False, obs_noise=0.0,
               measured_torque_includes_external=True)
    model, axes = D.batch_model(env.mjx_model, DISTS)
    base = env.ctrl_params
    s = C.PAPER_SETTINGS["heavy_load"]
    params = base.replace(kappa=jnp.asarray(KAPPA), lambda0=jnp.full(B, s["lambda0"], jnp.float32),
                          k0=jnp.full(B, s["k0"], jnp.float32))
    p_axes = C.vmap_axes(params, "kappa", "lambda0", "k0")
    keys = jax.random.split(jax.random.PRNGKey(7), B)
    batch = batch_lib.Batch(model=model, in_axes=axes, disturbance=DISTS, keys=keys, command=jnp.asarray(COMMANDS),
                            adapt=jnp.asarray(ADAPT), params=params, axes=p_axes, tiles=jnp.zeros((B, 2), jnp.int32))
    program = programs.compiled(config, batch, STEPS)
    reset, rollout_fn = program.reset, program.rollout
    args = batch.reset_args()
    s_ac = reset(*args)
    # (built as the sweeps build theirs: the same reset program, one compile for both)
    s_ar = jax.jit(lambda m, k, d, p, cm, a, t: VmapEnv(ar, m, axes).reset(k, d, p, p_axes, cm, a))(*args)
    # The same reset in both (a pure function of the key); then the poses.
    assert _tree_equal(s_ac.pipeline_state.qpos, s_ar.pipeline_state.qpos)
    d = s_ac.pipeline_state
    qpos = d.qpos.at[:, 9].set(FOLDED_CALF)
    qvel = d.qvel
    for i in AIRS:
        qpos = qpos.at[i, 2].set(1.0).at[i, 3:7].set(jnp.asarray(AIR_QUAT[i], jnp.float32))
        qvel = qvel.at[i, 0:6].set(jnp.asarray(AIR_QVEL[i], jnp.float32))
    # The first substep's stance reads the contacts of the last collision pass, the reset's (the
    # home pose's): marked "none", so the new poses' feet in the air are not taken for stance.
    impl = d._impl
    d = d.replace(qpos=qpos, qvel=qvel, _impl=impl.replace(contact=impl.contact.replace(dist=jnp.ones_like(impl.contact.dist))))
    s_ac, s_ar = s_ac.replace(pipeline_state=d), s_ar.replace(pipeline_state=d)
    policy = _constant_policy(RAW, Q_R)
    final_ac, rec = rollout_fn(policy, model, s_ac)
    # The PD env in the same kind of program (policy + env step; every State recorded): two
    # programs of different structure may round differently (XLA fuses each its own way).
    whole_state = lambda model, state, out, alive: state  # noqa: E731
    _, traj_ar = make_rollout(ar, axes, STEPS_AR, whole_state)(policy, model, s_ar)
    return dict(env=env, ar=ar, final_ac=final_ac, rec=jax.tree.map(np.asarray, rec), traj_ar=traj_ar)


def test_the_constant_policy_acts_as_built(runs):
    rec = runs["rec"]
    np.testing.assert_array_equal(rec.a, np.broadcast_to(c.Q_DEFAULT.astype(np.float32) + c.ACTION_SCALE * RAW, rec.a.shape))
    np.testing.assert_allclose(rec.q_ref, np.broadcast_to(c.Q_DEFAULT + Q_R, rec.q_ref.shape), atol=1e-6)


# ---- 1. the body-frame rotation -------------------------------------------------------------


def _imu(env, qpos, qvel):
    """(gyro, velocimeter) [3] each of MuJoCo C's sensors at qpos, qvel (mj_forward)."""
    m = env.mj_model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    g, v = env.ids.gyro_adr, env.ids.linvel_adr
    return d.sensordata[g:g + 3].copy(), d.sensordata[v:v + 3].copy()


def _check_velocity_obs(env, state, robots, gyro=True):
    qpos, qvel = np.asarray(state.pipeline_state.qpos), np.asarray(state.pipeline_state.qvel)
    v, o = np.asarray(state.obs["velocity"]), np.asarray(state.obs["state"])
    for i in robots:
        imu_gyro, linvel = _imu(env, qpos[i], qvel[i])
        np.testing.assert_allclose(v[i], linvel, atol=2e-5, err_msg=str(i))
        np.testing.assert_allclose(v[i], _rot(qpos[i, 3:7]).T @ qvel[i, 0:3], atol=2e-5, err_msg=str(i))
        if gyro:
            np.testing.assert_allclose(o[i, 0:3] / 0.25, imu_gyro, atol=2e-5, err_msg=str(i))
    np.testing.assert_array_equal(np.asarray(state.obs["privileged"])[:, :3], v)


def test_velocity_obs_is_the_velocimeter_for_yawed_pitched_moving_robots(runs):
    traj, ar = runs["traj_ar"], runs["ar"]
    for t in (0, STEPS - 1):
        step = _robot(traj, t)
        qpos, qvel = np.asarray(step.pipeline_state.qpos), np.asarray(step.pipeline_state.qvel)
        for i in AIRS:  # still turned away from the world frame, moving and in the air
            assert abs(float(a1_model.yaw(jnp.asarray(qpos[i, 3:7]))) - float(a1_model.yaw(jnp.asarray(AIR_QUAT[i])))) < 0.3
            assert abs(_rot(qpos[i, 3:7])[2, :2]).max() > 0.3  # pitched / rolled
            assert np.linalg.norm(qvel[i, 0:3]) > 0.5 and qpos[i, 2] > 0.7
        _check_velocity_obs(ar, step, range(B))  # no obs noise in this env: the gyro too
    _check_velocity_obs(runs["env"], runs["final_ac"], range(B), gyro=False)  # the sweep env's


def test_eval_records_gravity_yaw_and_velocity_by_hand(runs):
    """eval/rollout.py's records (Fig. 12's projected gravity, the heading behind the yaw drift and
    the start-frame path, v_body) against the rotation matrix, for yawed, pitched and rolled
    robots: R^T (0, 0, -1), atan2(R_10, R_00), R^T v. The last record is the final state's."""
    rec, final = runs["rec"], runs["final_ac"]
    qpos, qvel = np.asarray(final.pipeline_state.qpos), np.asarray(final.pipeline_state.qvel)
    for i in range(B):
        r = _rot(qpos[i, 3:7])
        np.testing.assert_allclose(rec.gravity[-1, i], r.T @ [0.0, 0.0, -1.0], atol=2e-6, err_msg=str(i))
        np.testing.assert_allclose(rec.yaw[-1, i], np.arctan2(r[1, 0], r[0, 0]), atol=2e-6, err_msg=str(i))
        np.testing.assert_allclose(rec.v_body[-1, i], r.T @ qvel[i, 0:3], atol=2e-5, err_msg=str(i))
        np.testing.assert_array_equal(rec.pos[-1, i], qpos[i, 0:3])
    for i in AIRS:  # tilted and turned: the test can tell R from R^T, and yaw from roll / pitch
        assert np.abs(rec.gravity[-1, i, :2]).max() > 0.3 and abs(rec.yaw[-1, i]) > 0.5, i


# ---- 2. stance gating and the adapt flag ----------------------------------------------------


def test_robots_in_the_air_keep_k_hat_zero(runs):
    rec = runs["rec"]
    np.testing.assert_array_equal(rec.contact[:, AIRS], 0.0)
    assert rec.pos[:, AIRS, 2].min() > 0.7
    np.testing.assert_array_equal(rec.k_hat[:, AIRS], 0.0)  # AIR adapts (adapt = 1), AIR0 does not
    np.testing.assert_array_equal(rec.tau_comp[:, AIRS], 0.0)
    np.testing.assert_array_equal(np.asarray(runs["final_ac"].info["ctrl"].k_hat)[list(AIRS)], 0.0)


def test_lifted_leg_keeps_k_hat_zero_while_stance_legs_adapt(runs):
    rec = runs["rec"]
    np.testing.assert_array_equal(rec.contact[:, PROPS, 0], 0.0)  # the folded FR leg stays up
    feet = np.asarray(runs["traj_ar"].pipeline_state.geom_xpos)[:STEPS][:, :, runs["ar"].ids.foot_geoms, 2]
    assert feet[:, list(PROPS), 0].min() > c.FOOT_RADIUS + 0.01
    np.testing.assert_array_equal(rec.contact[:, PROPS, 1:].max(0), 1.0)  # the other three carry the robot
    k_hat = rec.k_hat[:, PROPS]  # [T, 3, 12]
    np.testing.assert_array_equal(k_hat[..., 0:3], 0.0)  # FR hip, thigh, calf
    assert np.all(np.abs(k_hat[-1, :, 3:]) > 1e-5), k_hat[-1]  # FL, RR, RL adapt, under each disturbance


def test_rl2ac_with_adapt_zero_is_bit_equal_to_pd(runs):
    """The Baseline mode: RL2AC with adapt = 0 (and a robot with all feet in the air) steps
    exactly as the PD env does, from the same state and actions, step after step."""
    rec, traj, final = runs["rec"], runs["traj_ar"], runs["final_ac"]
    np.testing.assert_array_equal(rec.k_hat[:, BASES], 0.0)
    qpos_pd = np.asarray(traj.pipeline_state.qpos)[:STEPS]  # before its episode ends
    same = list(BASES + AIRS)
    for x_ac, x_pd in ((rec.pos, qpos_pd[..., :3]), (rec.q, qpos_pd[..., 7:19])):
        assert np.array_equal(x_ac[:, same], x_pd[:, same]), np.abs(x_ac[:, same] - x_pd[:, same]).max()
    for field in ("qpos", "qvel"):
        x_ac = np.asarray(getattr(final.pipeline_state, field))
        x_pd = np.asarray(getattr(traj.pipeline_state, field))[STEPS - 1]
        assert np.array_equal(x_ac[same], x_pd[same]), field
        for i in PROPS:  # adapting: no longer PD
            assert not np.array_equal(x_ac[i], x_pd[i]), (field, i)


# ---- 3. the auto-reset ----------------------------------------------------------------------


def test_auto_reset_keeps_disturbance_command_and_ctrl_params_and_redraws_the_actuator(runs):
    traj, env = runs["traj_ar"], runs["ar"]
    done = np.asarray(traj.done)
    np.testing.assert_array_equal(done, np.repeat((np.arange(STEPS_AR) == EPISODE - 1)[:, None], B, 1).astype(np.float32))
    np.testing.assert_array_equal(np.asarray(traj.info["truncation"])[EPISODE - 1], 1.0)
    np.testing.assert_array_equal(np.asarray(traj.info["step"])[EPISODE - 1:], [[0] * B, [1] * B])
    # respawned standing, so the robots in the air are back on the ground
    np.testing.assert_allclose(np.asarray(traj.pipeline_state.qpos)[EPISODE - 1, :, 2], c.HOME_HEIGHT, atol=1e-4)
    trunk = env.ids.trunk_body
    for t in (EPISODE - 2, EPISODE - 1, EPISODE):  # before, at and after the reset
        s = _robot(traj, t)
        qfrc = np.asarray(s.pipeline_state.qfrc_applied)
        np.testing.assert_array_equal(qfrc[:, 6:18], np.asarray(DISTS.joint_torque))
        np.testing.assert_array_equal(qfrc[:, :6], 0.0)
        xfrc = np.asarray(s.pipeline_state.xfrc_applied)  # [B, nbody, 6]
        np.testing.assert_array_equal(xfrc[:, trunk, :3], np.asarray(DISTS.push_force))
        assert np.count_nonzero(xfrc) == np.count_nonzero(np.asarray(DISTS.push_force))
        assert _tree_equal(s.info["disturbance"], DISTS), t
        np.testing.assert_array_equal(np.asarray(s.info["command"]), COMMANDS)
        np.testing.assert_allclose(np.asarray(s.obs["state"])[:, 6:9], COMMANDS * np.array([2.0, 2.0, 0.25]), rtol=1e-6)
        p = s.info["ctrl_params"]
        np.testing.assert_array_equal(np.asarray(p.kappa), KAPPA)
        for name in ("kp", "kd", "gamma0", "tau_limit"):
            np.testing.assert_array_equal(np.asarray(getattr(p, name)), getattr(runs["env"].ctrl_params, name), err_msg=name)
        np.testing.assert_array_equal(np.asarray(p.lambda0), C.PAPER_SETTINGS["heavy_load"]["lambda0"])
        np.testing.assert_array_equal(np.asarray(s.info["adapt"]), ADAPT)  # the Baseline / Proposed flag too
    acts = traj.info["actuator"]
    before, after = _robot(acts, EPISODE - 2), _robot(acts, EPISODE - 1)
    assert _tree_equal(_robot(acts, 0), before)  # one draw per episode
    for name, (lo, hi) in (("kp_factor", randomize.KP_FACTOR_RANGE), ("kd_factor", randomize.KD_FACTOR_RANGE),
                           ("motor_strength", randomize.MOTOR_STRENGTH_RANGE)):
        x0, x1 = np.asarray(getattr(before, name)), np.asarray(getattr(after, name))
        assert np.all(x0 != x1), name  # drawn again, for every robot (and every joint)
        assert x1.min() >= lo and x1.max() <= hi, name


# ---- 7. obs["state"] recomputed from qpos / qvel --------------------------------------------


def _clean_obs(qpos, qvel, command, last_act):
    """o_t [45] of one robot by hand: [omega 0.25, R^T g, command (2, 2, 0.25), q - q0, qd 0.05, a_{t-1}]."""
    qpos, qvel = np.asarray(qpos, np.float64), np.asarray(qvel, np.float64)
    gravity = _rot(qpos[3:7]).T @ np.array([0.0, 0.0, -1.0])
    return np.concatenate([qvel[3:6] * 0.25, gravity, command * np.array([2.0, 2.0, 0.25]),
                           qpos[7:19] - c.Q_DEFAULT, qvel[6:18] * 0.05, last_act])


def test_state_obs_recomputed_exactly_without_noise(runs):
    traj = runs["traj_ar"]
    qpos, qvel = np.asarray(traj.pipeline_state.qpos), np.asarray(traj.pipeline_state.qvel)
    obs = np.asarray(traj.obs["state"])
    hist = np.asarray(traj.obs["history"]).reshape(STEPS_AR, B, 5, 45)
    for t in range(STEPS_AR):
        reset = t == EPISODE - 1  # the new episode's first observation: no action yet
        for i in range(B):
            clean = _clean_obs(qpos[t, i], qvel[t, i], COMMANDS[i], np.zeros(12) if reset else RAW)
            np.testing.assert_allclose(obs[t, i], clean, atol=2e-6, err_msg=f"step {t} robot {i}")
        if reset:
            np.testing.assert_array_equal(hist[t], np.broadcast_to(obs[t][:, None], (B, 5, 45)))
        elif t > 0:  # the history shifts by one, newest first
            np.testing.assert_array_equal(hist[t, :, 0], obs[t])
            np.testing.assert_array_equal(hist[t, :, 1:], hist[t - 1, :, :4])
    assert np.abs(qvel[:STEPS, :, 6:18]).max() > 1.0  # joints moving: the qd entries are tested


def test_state_obs_within_the_noise_bounds_with_noise(runs):
    final = runs["final_ac"]  # the sweep env: obs_noise = 1
    qpos, qvel = np.asarray(final.pipeline_state.qpos), np.asarray(final.pipeline_state.qvel)
    obs = np.asarray(final.obs["state"], np.float64)
    noisy = NOISE_SCALE > 0
    for i in range(B):
        clean = _clean_obs(qpos[i], qvel[i], COMMANDS[i], RAW)
        err = np.abs(obs[i] - clean)
        assert np.all(err <= NOISE_SCALE + 2e-6), (i, np.flatnonzero(err > NOISE_SCALE + 2e-6))
        np.testing.assert_allclose(obs[i, ~noisy], clean[~noisy], atol=2e-6)
        # noise present: uniform over +-scale, so on average half the bound
        assert 0.3 < np.mean(err[noisy] / NOISE_SCALE[noisy]) < 0.7, i


# ---- 8. measured torque, pushes, the actuator model -----------------------------------------


def test_measured_torque_includes_the_external_torque_only_with_the_flag(runs):
    """Same states, same PD torques (adapt = 0 or all feet in the air): tau_meas of the env with
    the flag minus the sweep env's (without it) is the disturbance's joint torque."""
    off = np.asarray(runs["final_ac"].info["tau_meas"], np.float64)  # flag off
    on = np.asarray(runs["traj_ar"].info["tau_meas"], np.float64)[STEPS - 1]  # flag on
    ext = np.asarray(DISTS.joint_torque, np.float64)
    assert np.abs(ext[BASE_T]).max() > 5.0
    for i in BASES + AIRS:
        np.testing.assert_allclose(on[i] - off[i], ext[i], atol=1e-5, err_msg=str(i))
    assert np.abs(off[BASE_T]).max() > 1.0  # a real torque, not zeros


def test_pushes_are_xfrc_on_the_trunk_within_bounds_with_zero_z():
    fmax = 30.0
    env = A1Env(push_force_max=fmax, auto_reset=False)
    s = jax.jit(VmapEnv(env).reset)(jax.random.split(jax.random.PRNGKey(3), 16))
    push = np.asarray(s.info["disturbance"].push_force)  # [16, 3]
    assert np.all(np.abs(push[:, :2]) <= fmax) and np.all(push[:, 2] == 0.0)
    assert np.abs(push[:, :2]).max() > fmax / 2 and np.unique(push[:, 0]).size == 16  # spread, per robot
    xfrc = np.asarray(s.pipeline_state.xfrc_applied)  # [16, nbody, 6]
    np.testing.assert_array_equal(xfrc[:, env.ids.trunk_body, :3], push)
    assert np.count_nonzero(xfrc) == np.count_nonzero(push)  # nothing else: no torque, no other body
    np.testing.assert_array_equal(np.asarray(s.obs["privileged"])[:, 3:6], push)  # d_t


def test_actuator_deliver_by_hand():
    tau = np.array([50.0, -50.0, 10.0, -10.0, 0.0, 33.5, -40.0, 5.0, 20.0, -1.0, 2.0, 0.0], np.float32)
    qd = np.array([0.1, -0.1, 0.0, 2.0, -3.0, 0.02, 0.0, -0.04, 1.0, 0.5, -0.5, 10.0], np.float32)
    strength = np.linspace(0.8, 1.2, 12).astype(np.float32)
    friction = np.linspace(0.0, 1.1, 12).astype(np.float32)
    damping = np.linspace(0.2, 0.0, 12).astype(np.float32)
    got = np.asarray(actuator.deliver(jnp.asarray(tau), jnp.asarray(qd), jnp.asarray(strength),
                                      jnp.asarray(friction), jnp.asarray(damping), 33.5))
    t, v = tau.astype(np.float64), qd.astype(np.float64)
    want = strength * np.clip(t, -33.5, 33.5) - friction * np.tanh(v / 0.05) - damping * v
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-5)
    # entry 0 in full: 0.8 * 33.5 (clipped, then scaled) - 0 * tanh(2) - 0.2 * 0.1 = 26.78
    assert got[0] == pytest.approx(26.78, abs=1e-5)
    # entry 3: 0.8 + 3/11 * 0.4 strength, 0.3 Nm friction at 2 rad/s (tanh(40) = 1), damping 0.2 - 3/11 * 0.2
    s3, f3, d3 = 0.8 + 3 / 11 * 0.4, 3 / 11 * 1.1, 0.2 - 3 / 11 * 0.2
    assert got[3] == pytest.approx(-10.0 * s3 - f3 - d3 * 2.0, abs=1e-5)
    # nominal motor, no friction: the clipped command
    ideal = actuator.deliver(jnp.asarray(tau), jnp.asarray(qd), 1.0, 0.0, 0.0, 33.5)
    np.testing.assert_array_equal(np.asarray(ideal), np.clip(tau, -33.5, 33.5))


def test_env_delivers_the_actuator_models_torque_by_hand():
    """The env's wiring of actuator.deliver: one 1 kHz substep per policy step, so the second
    step's tau_meas is deliver(PD(Kp kp_factor, Kd kd_factor, a, q1, qd1), qd1, Table II strength
    x the disturbance's, the disturbance's friction and damping) at the first step's q1, qd1.
    Per-joint values, so swapping friction and damping (or dropping a factor) shows."""
    env = A1Env(law="pd", n_substeps=1, auto_reset=False, obs_noise=0.0, randomize_actuator=True)
    ramp = lambda lo, hi: jnp.linspace(lo, hi, 12, dtype=jnp.float32)  # noqa: E731
    dist = D.none().replace(joint_friction=ramp(0.2, 1.0), joint_damping=ramp(0.6, 0.05), motor_strength=ramp(0.7, 0.95))
    step = jax.jit(env.step)
    action = jnp.asarray(np.random.default_rng(1).uniform(-2.0, 2.0, 12), jnp.float32)
    s1 = step(jax.jit(env.reset_with)(jax.random.PRNGKey(5), dist), action)
    s2 = step(s1, action)
    q1 = np.asarray(s1.pipeline_state.qpos[7:19], np.float64)
    qd1 = np.asarray(s1.pipeline_state.qvel[6:18], np.float64)
    act = s1.info["actuator"]
    kp, kd = c.KP * float(act.kp_factor), c.KD * float(act.kd_factor)
    assert abs(kp - c.KP) > 0.1 and abs(kd - c.KD) > 0.005  # Table II factors drawn
    a = c.Q_DEFAULT + c.ACTION_SCALE * np.asarray(action, np.float64)
    tau_cmd = kp * (a - q1) - kd * qd1
    strength = np.asarray(act.motor_strength, np.float64) * np.asarray(dist.motor_strength, np.float64)
    fric, damp = np.asarray(dist.joint_friction, np.float64), np.asarray(dist.joint_damping, np.float64)
    deliver = lambda f, d, s: s * np.clip(tau_cmd, -c.TORQUE_LIMIT, c.TORQUE_LIMIT) - f * np.tanh(qd1 / actuator.V_STRIBECK) - d * qd1  # noqa: E731
    want = deliver(fric, damp, strength)
    got = np.asarray(s2.info["tau_meas"], np.float64)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)
    # the test can tell: joints move, and each wrong wiring is off by far more than the tolerance
    assert np.abs(qd1).max() > 0.2
    for wrong in (deliver(damp, fric, strength), deliver(fric, damp, np.asarray(act.motor_strength, np.float64)),
                  deliver(fric, damp, np.asarray(dist.motor_strength, np.float64)), deliver(0.0, 0.0, strength)):
        assert np.abs(wrong - want).max() > 0.05


# ---- 4. the sweeps: how Original / Baseline / Proposed are built ----------------------------


SWEEP_DIST = D.leg_torque("FR").replace(payload_mass=jnp.float32(3.0))
SWEEP_MODES = ("original", "baseline", "proposed")


def test_sweep_rows_give_each_mode_its_disturbance_and_adapt_flag():
    cond = sweeps.Condition("rf", SWEEP_DIST, modes=SWEEP_MODES)
    groups, rows = sweeps.rows([cond], 2)
    assert [m for _, m in groups] == list(SWEEP_MODES)
    assert [r.group for r in rows] == [0, 0, 1, 1, 2, 2]
    for r in rows:
        mode = SWEEP_MODES[r.group]
        assert _tree_equal(r.disturbance, D.none() if mode == "original" else SWEEP_DIST), mode
        assert r.adapt == (mode == "proposed"), mode
        assert r.command == cond.command and r.settings == cond.settings and r.tile is None


@pytest.fixture(scope="module")
def sweep_run(request):
    """One tiny sweep (2 robots x 3 modes x 0.2 s, untrained policy); the reset state, the model
    and the final state of its rollout are caught on their way."""
    seen = {}
    real = programs.compiled

    def spy(*args):
        program = real(*args)

        def reset_spy(model, *rest):
            seen["model"], seen["reset"] = model, program.reset(model, *rest)
            return seen["reset"]

        def rollout_spy(policy, model, state):
            seen["final"], rec = program.rollout(policy, model, state)
            return seen["final"], rec

        return programs.Program(reset_spy, rollout_spy)

    mp = pytest.MonkeyPatch()
    mp.setattr(programs, "compiled", spy)
    mp.setattr(sweeps, "MIN_CHUNK", B)  # the batch of `runs` (8 robots), not the other files' 32: its program
    request.addfinalizer(mp.undo)
    cond = sweeps.Condition("rf", SWEEP_DIST, modes=SWEEP_MODES, settings=dict(C.PAPER_SETTINGS["leg_torque"]))
    policy = jax.jit(policies.untrained_policy)(jax.random.PRNGKey(0))  # random weights, as --checkpoint untrained
    groups = sweeps.run([cond], policy, num_robots=2, seconds=SECONDS,
                        warmup=0.05, progress=False)
    return groups, seen


def test_sweep_original_has_no_disturbance_baseline_k_hat_zero_proposed_adapts(sweep_run):
    groups, seen = sweep_run
    by_mode = {g.mode: g for g in groups}
    assert set(by_mode) == set(SWEEP_MODES)
    # robots 0-1 original, 2-3 baseline, 4-5 proposed (6-7 pad the batch of 8 with the last row)
    mode = np.array(["original"] * 2 + ["baseline"] * 2 + ["proposed"] * 4)
    orig = mode == "original"
    np.testing.assert_array_equal(np.asarray(seen["reset"].info["adapt"]), (mode == "proposed").astype(np.float32))
    tau = np.asarray(seen["final"].info["disturbance"].joint_torque)
    np.testing.assert_array_equal(tau[orig], 0.0)
    np.testing.assert_array_equal(tau[~orig], np.broadcast_to(np.asarray(SWEEP_DIST.joint_torque), tau[~orig].shape))
    qfrc = np.asarray(seen["final"].pipeline_state.qfrc_applied)[:, 6:18]
    np.testing.assert_array_equal(qfrc[orig], 0.0)
    np.testing.assert_array_equal(qfrc[~orig], tau[~orig])
    trunk = programs.env(programs.eval_config()).ids.trunk_body
    mass = np.asarray(seen["model"].body_mass)[:, trunk]
    np.testing.assert_allclose(mass[orig], c.MASS_TRUNK, rtol=1e-6)
    np.testing.assert_allclose(mass[~orig], c.MASS_TRUNK + 3.0, rtol=1e-6)
    # K_hat: zero for Original and Baseline (adapt = 0), adapting for Proposed
    k_hat = np.asarray(seen["final"].info["ctrl"].k_hat)
    np.testing.assert_array_equal(k_hat[mode != "proposed"], 0.0)
    assert np.all(np.abs(k_hat[mode == "proposed"]).max(-1) > 1e-4)
    for m in ("original", "baseline"):
        np.testing.assert_array_equal(by_mode[m].mean_trace["k_hat"], 0.0)
        np.testing.assert_array_equal(by_mode[m].mean_trace["tau_comp"], 0.0)
    assert np.abs(by_mode["proposed"].mean_trace["k_hat"][-1]).max() > 1e-4


# ---- 5. resume ------------------------------------------------------------------------------

NUM_ENVS, UNROLL, EPISODE_FAKE = 4, 4, 6
FAKE_STEPS = NUM_ENVS * UNROLL


def _cli_args(output_dir, iterations, *extra):
    return ["--num-envs", str(NUM_ENVS), "--ppo.unroll-length", str(UNROLL), "--ppo.num-minibatches", "2",
            "--ppo.num-epochs", "2", "--episode-length", str(EPISODE_FAKE), "--num-timesteps",
            str(iterations * FAKE_STEPS), "--output-dir", str(output_dir), "--checkpoint-interval", "1",
            "--log-interval", "1", "--eval-interval", "0", *extra]


def _fake_env():
    return FakeA1Env(episode_length=EPISODE_FAKE)


FIELDS = ("params", "opt_state", "normalizer", "key")


def test_resume_restores_all_four_fields_and_two_resumes_write_identical_checkpoints(tmp_path, monkeypatch):
    saved, starts = {}, []
    real_save, real_run = checkpoint.Checkpointer.save, loop.run

    def save_spy(self, iteration, state, meta):
        saved.setdefault(iteration, []).append(loop.host_copy(state))
        return real_save(self, iteration, state, meta)

    def run_spy(trainer, start):  # copied before the first iteration donates its buffers
        starts.append((start.iteration, start.env_steps, loop.host_copy(start.state)))
        return real_run(trainer, start)

    monkeypatch.setattr(checkpoint.Checkpointer, "save", save_spy)
    monkeypatch.setattr(loop, "run", run_spy)
    a, b = tmp_path / "a", tmp_path / "b"
    assert train_cli.main(_cli_args(a, 1), env=_fake_env()) == 0
    shutil.copytree(a, b)
    (written,) = saved[1]
    for out in (a, b):
        assert train_cli.main(_cli_args(out, 2, "--resume"), env=_fake_env()) == 0
    fresh, resumed_a, resumed_b = starts
    for iteration, env_steps, state in (resumed_a, resumed_b):
        assert (iteration, env_steps) == (1, FAKE_STEPS)
        for field in FIELDS:  # each of the four, as saved
            assert _tree_equal(getattr(state, field), getattr(written, field)), field
    # the saved state is not the fresh one in any field (so the comparison above can fail)
    fresh_state = fresh[2]
    for field in FIELDS:
        assert not _tree_equal(getattr(fresh_state, field), getattr(written, field)), field
    # the two resumed runs saved bit-identical states, and wrote bit-identical checkpoints
    s_a, s_b = saved[2]
    assert _tree_equal(s_a, s_b)
    tree_a, meta_a = checkpoint_io.restore(a / checkpoint_io.CHECKPOINTS_SUBDIR / "2")
    tree_b, meta_b = checkpoint_io.restore(b / checkpoint_io.CHECKPOINTS_SUBDIR / "2")
    assert _tree_equal(tree_a, tree_b)
    assert (meta_a["iteration"], meta_a["env_steps"]) == (meta_b["iteration"], meta_b["env_steps"]) == (2, 2 * FAKE_STEPS)
    assert not _tree_equal(s_a.params, written.params)  # it trained on


# ---- 6. the observation normaliser ----------------------------------------------------------


def test_normaliser_statistics_after_an_update_are_the_batchs():
    config = TrainConfig(env_name="fake", num_envs=NUM_ENVS, num_timesteps=FAKE_STEPS, episode_length=EPISODE_FAKE,
                         output_dir="unused", ppo=PPOConfig(unroll_length=UNROLL, num_minibatches=2, num_epochs=2))
    trainer = loop.make_trainer(config, _fake_env())
    networks, ppo = trainer.networks, config.ppo
    assert ppo.normalize_observations

    @jax.jit
    def collect_update(state, key):
        env_state = trainer.env.reset(jax.random.split(key, NUM_ENVS))
        policy = rollout.make_behaviour_policy(networks, state.params, state.normalizer, ppo)
        _, data = rollout.collect(trainer.env, env_state, policy, key, UNROLL)
        new, _ = update.update(state, data, networks, trainer.optimizer, ppo)
        return new, {k: data.observation[k] for k in NORMALIZED_KEYS}

    state0 = loop.fresh_start(trainer).state
    state1, obs1 = collect_update(state0, jax.random.PRNGKey(1))
    state2, obs2 = collect_update(state1, jax.random.PRNGKey(2))
    for state, batches in ((state1, [obs1]), (state2, [obs1, obs2])):
        norm = state.normalizer
        n = sum(UNROLL * NUM_ENVS for _ in batches)
        assert int(norm.count.lo) == n and int(norm.count.hi) == 0
        for k in NORMALIZED_KEYS:
            x = np.concatenate([np.asarray(o[k], np.float64).reshape(-1, o[k].shape[-1]) for o in batches])
            assert x.shape[0] == n
            np.testing.assert_allclose(np.asarray(norm.mean[k]), x.mean(0), rtol=1e-5, atol=1e-6, err_msg=k)
            np.testing.assert_allclose(np.asarray(norm.std[k]), np.sqrt(x.var(0) + STD_EPS), rtol=1e-5, atol=1e-6, err_msg=k)
        assert np.asarray(x).std(0).max() > 0.01  # the batch varies: the test can tell
