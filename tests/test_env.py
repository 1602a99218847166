"""Tests of the A1 MJX env (envs/a1/env.py): CPU, 1-4 robots, a few seconds of simulated time.

Jitted functions are built once per module (MJX compiles slowly on the CPU, PITFALLS.md).
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax import envs as brax_envs
from mujoco import mjx

import envs  # noqa: F401  (registers rl2ac_a1)
from envs.a1 import constants as c
from envs.a1 import disturbance as D
from envs.a1 import model as a1_model
from envs.a1 import randomize, rewards
from envs.a1.env import A1Env, EnvConfig, VmapEnv, training_env
from rl2ac_jax import controller as C

QUIET = dict(randomize_actuator=False, obs_noise=0.0, init_joint_noise=0.0, auto_reset=False)
# Robots of the disturbance tests: nominal, a payload, the paper's RF-leg torque (our FR).
# The payload is 5 kg, not 10: without a policy there is no balance feedback, and at 10 kg the
# open-loop standing action tips over in pitch within 2 s under PD and RL2AC alike (the rear legs
# buckle); at 5 kg it stands, sags measurably under PD, and RL2AC has a steady state to recover.
PAYLOAD = 5.0
# One batch, one RL2AC program for every rollout here: robots 0-2 run PD (adapt 0: RL2AC is then
# PD exactly), 3-5 the same robots with RL2AC adapting; 6-7 are one robot twice (the same key),
# undisturbed and under the FR-leg torque from 0.1 s on (onset), under PD.
DISTS = D.stack([D.none(), D.payload(PAYLOAD), D.leg_torque("FR")] * 2 + [D.none(), D.leg_torque("FR", onset=0.1)])
ADAPT = jnp.array([0, 0, 0, 1, 1, 1, 0, 0], jnp.float32)
NB = 8
PD_NOMINAL, PD_PAYLOAD, PD_TORQUE, AC_NOMINAL, AC_PAYLOAD, AC_TORQUE, SAME, ONSET = range(NB)
STEPS = 100  # policy steps of every rollout here (2 s): one compiled scan for all tests


def _rollout_fn(venv):
    """Jitted: n policy steps with a fixed action per robot; returns the final state and per step
    (base height, done, qpos, applied FR-leg torque)."""

    @functools.partial(jax.jit, static_argnums=2)
    def run(state, action, n):
        def body(s, _):
            s = venv.step(s, action)
            d = s.pipeline_state
            return s, (d.qpos[:, 2], s.done, d.qpos, d.qfrc_applied[:, 6:9])

        return jax.lax.scan(body, state, None, n)

    return run


def _keys(n, seed=0):
    return jax.random.split(jax.random.PRNGKey(seed), n)


def _batch_keys():
    k3 = _keys(3)
    return jnp.concatenate([k3, k3, jnp.stack([_keys(1)[0]] * 2)])


@pytest.fixture(scope="module")
def batch():
    gains = EnvConfig()  # the env's PD gains (Kp 30, Kd 0.75)
    params = C.Params(kp=gains.kp, kd=gains.kd, kappa=1.2, lambda0=3.0, k0=20.0, gamma0=5.0, tau_limit=c.TORQUE_LIMIT)
    env = A1Env(law="rl2ac", ctrl_params=params, **QUIET)
    model, axes = D.batch_model(env.mjx_model, DISTS)
    venv = VmapEnv(env, model, axes)
    reset = jax.jit(lambda k: venv.reset(k, DISTS, command=jnp.zeros(3), adapt=ADAPT))
    return env, venv, reset, _rollout_fn(venv)


def _with_q_r(a):
    """[12] joint action -> [NB, 24] (q_r = 0: RL2AC's q_ref is the default pose)."""
    return jnp.broadcast_to(jnp.concatenate([a, jnp.zeros(12)]), (NB, 24))


@pytest.fixture(scope="module")
def still(batch):
    """2 s of every robot of the batch with the zero action."""
    env, venv, reset, run = batch
    return run(reset(_batch_keys()), jnp.zeros((NB, 24)), STEPS)


@pytest.fixture(scope="module")
def standing_action(batch, still):
    """The action a trained policy would hold to stand at q_default (nominal robot).

    Under PD toward q_default the robot sags to q_ss; a <- a + 0.65 (q_default - q_ss) converges to
    the a whose PD torque holds the weight at q_default (the feed-forward 'term m' of Eq. 5); the
    legs couple through the ground, so the full step overshoots. The first q_ss is `still`'s (a = 0);
    measured error per step 0.146, 0.047, 0.016, 0.0063 rad: three more 2 s rollouts.
    """
    env, venv, reset, run = batch
    a, s = jnp.zeros(12), still[0]
    for _ in range(8):
        q_ss = s.pipeline_state.qpos[PD_NOMINAL, 7:19]
        if float(jnp.abs(env.q_default - q_ss).max()) < 0.008:
            return a
        a = a + 0.65 * (env.q_default - q_ss) / c.ACTION_SCALE
        s, _ = run(reset(_batch_keys()), _with_q_r(a), STEPS)
    raise AssertionError(f"no standing action: |q_default - q_ss| = {float(jnp.abs(env.q_default - q_ss).max()):.4f}")


# ---- registration, shapes ------------------------------------------------------------------


def test_registered_with_brax_and_pipeline_state_is_mjx_data():
    env = brax_envs.get_environment("rl2ac_a1", law="rl2ac")
    assert isinstance(env, A1Env) and env.action_size == 24
    assert brax_envs.get_environment("rl2ac_a1").action_size == 12
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert isinstance(state.pipeline_state, mjx.Data)
    assert float(state.pipeline_state.qpos[2]) == pytest.approx(c.HOME_HEIGHT, abs=1e-4)
    sizes = env.observation_size
    assert sizes["state"] == (45,) and sizes["history"] == (225,)
    assert sizes["velocity"] == (3,) and sizes["q"] == (12,) and sizes["privileged"] == (3 + 3 + 187,)


def test_training_batch_shapes_no_nan_and_randomized_per_robot():
    env = A1Env(command_mode="heading")  # legged_gym's heading commands (the yaw_rate mode: every other test)
    venv = training_env(env, 4, jax.random.PRNGKey(1))
    state = jax.jit(venv.reset)(_keys(4))
    step = jax.jit(venv.step)
    for i in range(3):
        prev = state
        state = step(state, 0.5 * jax.random.normal(jax.random.PRNGKey(i), (4, 12)))
    for name, x in state.obs.items():
        assert x.shape[0] == 4 and bool(jnp.all(jnp.isfinite(x))), name
    assert state.reward.shape == (4,) and state.done.shape == (4,)
    assert bool(jnp.all(jnp.isfinite(state.reward)))
    assert set(f"reward/{k}" for k in rewards.TERMS) <= set(state.metrics)  # Table I + legged_gym's 3
    # Table II: the actuator factors differ between robots and lie in their ranges.
    act = state.info["actuator"]
    for x, (lo, hi) in ((act.kp_factor, randomize.KP_FACTOR_RANGE), (act.kd_factor, randomize.KD_FACTOR_RANGE),
                        (act.motor_strength, randomize.MOTOR_STRENGTH_RANGE)):
        x = np.asarray(x)
        assert x.min() >= lo and x.max() <= hi and np.unique(x.round(6)).size > 1
    # The history is o_t, o_{t-1}, ... newest first: the previous step's five observations
    # shifted back by one (the oldest dropped), o_t in front (a robot just reset: o_t five times).
    hist, prev_hist = np.asarray(state.obs["history"]), np.asarray(prev.obs["history"])
    np.testing.assert_array_equal(hist[:, :45], np.asarray(state.obs["state"]))
    done = np.asarray(state.done) > 0
    np.testing.assert_array_equal(hist[~done, 45:], prev_hist[~done, :180])
    np.testing.assert_array_equal(hist[done], np.tile(np.asarray(state.obs["state"])[done], 5))
    assert not np.array_equal(hist[:, 45:90], hist[:, :45])  # the observations differ: the test can tell
    # Heading mode: each robot's yaw-rate command turns it toward its own sampled heading.
    heading = np.asarray(state.info["heading"])
    yaw = np.asarray(a1_model.yaw(state.pipeline_state.qpos[:, 3:7]))
    want = np.clip(0.5 * np.arctan2(np.sin(heading - yaw), np.cos(heading - yaw)), -1.0, 1.0)
    np.testing.assert_allclose(np.asarray(state.info["command"])[:, 2], want, atol=1e-5)
    assert np.all(np.abs(heading) <= np.pi) and np.unique(heading.round(4)).size == 4


def test_heading_command_by_hand_and_its_default():

    from envs.a1.config import CommandConfig, TerrainConfig

    assert not EnvConfig().heading_command and EnvConfig(commands=CommandConfig(mode="heading")).heading_command
    rough = TerrainConfig(kind="rough", curriculum=True)
    assert EnvConfig(terrain=rough).heading_command  # "auto": on with the curriculum
    assert not EnvConfig(terrain=rough, commands=CommandConfig(mode="yaw_rate")).heading_command
    env = A1Env(command_mode="heading")
    cmd = jnp.array([0.5, 0.1, 0.3])
    for heading, yaw, want in ((np.pi / 2, 0.0, np.pi / 4), (3.0, -3.0, 0.5 * (6.0 - 2 * np.pi)), (3.0, 0.0, 1.0)):
        got = np.asarray(env._follow_heading(cmd, jnp.float32(heading), jnp.float32(yaw)))
        np.testing.assert_allclose(got, [0.5, 0.1, want], atol=1e-6)  # wrapped, clipped to command_yaw
    np.testing.assert_array_equal(np.asarray(A1Env()._follow_heading(cmd, 1.0, 0.0)), np.asarray(cmd))


def test_table2_model_fields_in_range_and_differ():
    env = A1Env()
    model, axes = randomize.randomize_model(env.mjx_model, _keys(8, seed=3))
    b = env.ids.trunk_body
    m0, c0 = float(env.mjx_model.body_mass[b]), np.asarray(env.mjx_model.body_ipos[b])
    mass = np.asarray(model.body_mass[:, b])
    payload = mass - m0
    assert payload.min() >= -1.0 - 1e-5 and payload.max() <= 2.0 + 1e-5 and np.ptp(payload) > 0.1
    # CoM = payload-combined CoM (payload at the trunk origin) + a shift within +-0.05 per axis.
    shift = np.asarray(model.body_ipos[:, b]) - (m0 * c0)[None] / mass[:, None]
    assert np.abs(shift).max() <= 0.05 + 1e-5 and np.ptp(shift[:, 0]) > 0.01
    mu = np.asarray(model.geom_friction[:, :, 0])
    assert mu.min() >= 0.2 and mu.max() <= 1.25 and np.ptp(mu[:, 0]) > 0.05
    assert np.all(mu == mu[:, :1])  # one coefficient per robot, on every geom
    assert axes.body_mass == 0 and axes.geom_friction == 0 and axes.dof_damping is None


# ---- standing, payload, torque disturbance --------------------------------------------------


def test_stands_two_seconds_under_pd_at_default_pose(still):
    state, (h, done, _, _) = still
    h0, done0 = np.asarray(h[:, PD_NOMINAL]), np.asarray(done[:, PD_NOMINAL])
    assert done0.max() == 0.0
    assert 0.24 < h0[-25:].mean() < 0.31  # the A1 stands at about 0.28 m under Kp = 30
    g = np.asarray(state.obs["state"][PD_NOMINAL, 3:6])
    assert g[2] < -0.99  # upright


def test_payload_lowers_height_and_rl2ac_recovers_most_of_it(batch, standing_action):
    _, _, reset, run = batch
    # RL2AC gets q_ref = the default pose: the configuration the policy reaches without payload.
    # 4 s (two of the module's 2 s rollouts): under Kp 30 the PD sag is smaller than under Kp 20,
    # and so are phi = a - q_ref and the error that drive Eq. (12): RL2AC adapts more slowly
    # (measured sag ratio RL2AC / PD: 0.60 at 2 s, 0.30 at 4 s, 0.21 at 6 s).
    ac = _with_q_r(standing_action)
    s, (_, done1, _, _) = run(reset(_batch_keys()), ac, STEPS)
    _, (h, done2, _, _) = run(s, ac, STEPS)
    nominal = np.asarray(h[-25:, PD_NOMINAL]).mean()
    loaded_pd = np.asarray(h[-25:, PD_PAYLOAD]).mean()
    loaded_ac = np.asarray(h[-25:, AC_PAYLOAD]).mean()
    for done in (done1, done2):
        assert float(done[:, [PD_NOMINAL, PD_PAYLOAD, AC_NOMINAL, AC_PAYLOAD]].max()) == 0.0
    assert nominal - loaded_pd > 0.005, (nominal, loaded_pd)  # measurably lower (measured 8.6 mm under Kp 30)
    assert (nominal - loaded_ac) < 0.4 * (nominal - loaded_pd), (nominal, loaded_pd, loaded_ac)


def test_rf_leg_torque_moves_those_joints_its_way(still):
    state, _ = still
    q = np.asarray(state.pipeline_state.qpos[:, 7:19])
    dq = q[PD_TORQUE, 0:3] - q[PD_NOMINAL, 0:3]  # FR leg: disturbed minus nominal
    assert np.all(np.sign(dq) == np.sign(D.RF_LEG_TORQUE)), dq
    assert np.abs(dq).min() > 0.02


def test_leg_torque_with_an_onset_acts_from_then_on(still):
    """D.leg_torque(onset=0.1): for the first 5 policy steps (0.1 s) the robot moves exactly as
    the undisturbed one, with no applied torque; from the 6th on the torque is applied and the two
    part. Same keys, no randomization, so the two robots are otherwise the same robot."""
    _, (_, _, qpos, applied) = still
    for i in range(7):
        q = np.asarray(qpos[i, :, 7:19])
        if i < 5:
            np.testing.assert_array_equal(q[ONSET], q[SAME])
            np.testing.assert_array_equal(np.asarray(applied[i, ONSET]), 0.0)
        else:
            np.testing.assert_allclose(np.asarray(applied[i, ONSET]), D.RF_LEG_TORQUE, rtol=1e-6)
    assert np.abs(q[ONSET, 0:3] - q[SAME, 0:3]).max() > 1e-3
    with pytest.raises(ValueError, match="onset=-1.0: must be >= 0"):
        D.leg_torque("FR", onset=-1.0)


# ---- reward terms, termination, auto-reset --------------------------------------------------


def test_stack_gathers_shared_disturbances_row_for_row():
    """stack() stacks the distinct objects once and gathers: the batch is row for row what
    stacking every row's leaves gives, shared objects, equal copies and order included."""
    heavy, torque = D.payload(19.0, (0.1, 0.0, 0.0)), D.leg_torque("RL", onset=0.5)
    items = [heavy, torque, heavy, D.payload(19.0, (0.1, 0.0, 0.0)), D.none(), torque, D.sim_to_real()]
    got = D.stack(items)
    want = jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *items)
    for name in ("payload_mass", "payload_offset", "joint_torque", "joint_friction", "joint_damping",
                 "motor_strength", "push_force", "onset"):
        g, w = np.asarray(getattr(got, name)), getattr(want, name)
        assert g.shape == w.shape == (len(items),) + np.shape(getattr(items[0], name)), name
        np.testing.assert_array_equal(g, w, err_msg=name)
    assert float(got.onset[5]) == 0.5 and float(got.joint_torque[1, 9]) != 0.0
    with pytest.raises(ValueError, match="no disturbances"):
        D.stack([])


def test_reward_terms_by_hand():
    # tracking: exp(-|(0.4, 0.1) - (0.5, 0)|^2 / 0.25) = exp(-0.02 / 0.25) = exp(-0.08)
    np.testing.assert_allclose(rewards.tracking_lin_vel(jnp.array([0.4, 0.1]), jnp.array([0.5, 0.0])), np.exp(-0.08), rtol=1e-6)
    np.testing.assert_allclose(rewards.tracking_ang_vel(0.3, 0.0), np.exp(-0.09 / 0.25), rtol=1e-6)
    assert float(rewards.lin_vel_z(0.5)) == pytest.approx(0.25)
    assert float(rewards.ang_vel_xy(jnp.array([1.0, 2.0]))) == pytest.approx(5.0)
    assert float(rewards.orientation(jnp.array([0.1, -0.2]))) == pytest.approx(0.05)
    assert float(rewards.dof_acc(jnp.full(12, 10.0))) == pytest.approx(1200.0)
    tau, qd = jnp.arange(12.0) - 5.0, jnp.ones(12) * 2.0
    assert float(rewards.joint_power(tau, qd)) == pytest.approx(2.0 * float(jnp.abs(tau).sum()))
    assert float(rewards.power_distribution(tau, qd)) == pytest.approx(np.var(2.0 * np.asarray(tau)), rel=1e-5)
    assert float(rewards.base_height(0.25, 0.30)) == pytest.approx(0.0025)
    # foot clearance: one foot 0.02 m high moving at 0.5 m/s: (0.08 - 0.02)^2 * 0.5 = 0.0018
    z = jnp.array([0.02, 0.08, 0.0, 0.0])
    v = jnp.array([[0.3, 0.4], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    assert float(rewards.foot_clearance(z, v, 0.08)) == pytest.approx(0.0018)
    a, a1, a2 = jnp.ones(12), jnp.zeros(12), jnp.ones(12)
    assert float(rewards.action_rate(a, a1)) == pytest.approx(12.0)
    assert float(rewards.action_smoothness(a, a1, a2)) == pytest.approx(48.0)  # (1 - 0 + 1)^2 * 12


def test_reward_terms_are_found_by_their_weights_name_and_zero_weights_are_not_computed():
    """rewards.terms: one function per RewardConfig weight, called with the step quantities its
    arguments name; a term whose weight is 0 reads 0 even where its function would not (or would
    fail: its quantities need not be there)."""
    import inspect

    step = {"v_xy": jnp.array([0.4, 0.1]), "cmd_xy": jnp.array([0.5, 0.0]), "w_z": 0.3, "cmd_w_z": 0.0,
            "sigma": 0.25, "v_z": 0.5, "w_xy": jnp.array([1.0, 2.0]), "gravity_xy": jnp.array([0.1, -0.2]),
            "qdd": jnp.full(12, 10.0), "tau": jnp.arange(12.0) - 5.0, "qd": jnp.ones(12) * 2.0, "h": 0.25,
            "h_des": 0.30, "foot_z": jnp.zeros(4), "foot_v_xy": jnp.ones((4, 2)), "clearance_target": 0.08,
            "a": jnp.ones(12), "a_prev": jnp.zeros(12), "a_prev2": jnp.ones(12), "air_time": jnp.full(4, 0.7),
            "first_contact": jnp.ones(4), "knee_contact": jnp.array([1.0, 0.0, 0.0, 1.0]), "q": jnp.zeros(12),
            "lower": -jnp.ones(12), "upper": jnp.ones(12)}
    got = rewards.terms(rewards.RewardConfig(), step)
    assert tuple(got) == rewards.TERMS == tuple(rewards.WEIGHTS) + tuple(rewards.EXTRA_WEIGHTS)
    for name in rewards.TERMS:
        fn = getattr(rewards, name)
        assert float(got[name]) == pytest.approx(float(fn(**{k: step[k] for k in inspect.signature(fn).parameters})))
    assert float(got["lin_vel_z"]) == pytest.approx(0.25) and float(got["collision"]) == 2.0
    off = rewards.terms(rewards.RewardConfig(lin_vel_z=0.0, collision=0.0), {k: v for k, v in step.items() if k != "knee_contact"})
    assert float(off["lin_vel_z"]) == 0.0 and float(off["collision"]) == 0.0
    assert float(off["tracking_lin_vel"]) == pytest.approx(float(got["tracking_lin_vel"]))


def test_env_reward_wiring_matches_terms_of_its_own_state():
    env = A1Env(**QUIET)
    state = jax.jit(env.reset_with)(jax.random.PRNGKey(0), command=jnp.array([0.5, 0.0, 0.2]))
    action = 0.3 * jnp.ones(12)
    new = jax.jit(env.step)(state, action)
    dt = env.dt
    v = np.asarray(new.obs["velocity"])
    w_z = float(new.pipeline_state.qvel[5])
    expect = {
        "tracking_lin_vel": np.exp(-np.sum((v[:2] - [0.5, 0.0]) ** 2) / 0.25),
        "tracking_ang_vel": np.exp(-((w_z - 0.2) ** 2) / 0.25),
        "lin_vel_z": v[2] ** 2,
        "action_rate": 12 * 0.3**2,
        "action_smoothness": 12 * 0.3**2,
        "base_height": (float(new.pipeline_state.qpos[2]) - 0.30) ** 2,
    }
    for name, value in expect.items():
        np.testing.assert_allclose(float(new.metrics[f"reward/{name}"]), rewards.WEIGHTS[name] * dt * value, rtol=2e-4, err_msg=name)
    # The total: all 15 terms (Table I + legged_gym's 3), clipped at 0 (only_positive).
    total = sum(float(new.metrics[f"reward/{k}"]) for k in rewards.TERMS)
    assert float(new.reward) == pytest.approx(max(total, 0.0), rel=1e-5)


@pytest.fixture(scope="module")
def single():
    """One RL2AC robot, no actuator randomization, 3-step episodes from step 0 (random_initial_step
    off: the time-outs below count the episode's steps from 0): its jitted reset and step."""
    env = A1Env(law="rl2ac", randomize_actuator=False, episode_length=3, random_initial_step=False)
    return env, jax.jit(env.reset), jax.jit(env.step)


def test_fall_terminates_and_auto_resets_apart_from_truncation(single):
    env, reset, step = single
    state = reset(jax.random.PRNGKey(0))
    # A fall: the trunk put 0.08 m above the ground.
    fallen = state.replace(pipeline_state=state.pipeline_state.replace(qpos=state.pipeline_state.qpos.at[2].set(0.08)))
    after = step(fallen, jnp.zeros(24))
    assert float(after.done) == 1.0 and float(after.info["truncation"]) == 0.0 and float(after.metrics["fall"]) == 1.0
    assert int(after.info["step"]) == 0  # a new episode
    assert float(after.pipeline_state.qpos[2]) == pytest.approx(c.HOME_HEIGHT, abs=1e-4)
    np.testing.assert_allclose(np.asarray(after.obs["q"]), np.asarray(after.pipeline_state.qpos[7:19] - env.q_default), atol=1e-6)
    # A time-out: done with truncation set, not a fall.
    s = state
    dones = []
    for _ in range(3):
        s = step(s, jnp.zeros(24))
        dones.append((float(s.done), float(s.info["truncation"])))
    assert dones == [(0.0, 0.0), (0.0, 0.0), (1.0, 1.0)]
    # A simulation that diverged (a NaN velocity, positions still finite): a fall, reset at once.
    blown = state.replace(pipeline_state=state.pipeline_state.replace(qvel=state.pipeline_state.qvel.at[7].set(jnp.nan)))
    after = step(blown, jnp.zeros(24))
    assert float(after.done) == 1.0 and float(after.metrics["fall"]) == 1.0
    assert float(after.metrics["termination/nonfinite"]) == 1.0 and int(after.info["step"]) == 0
    for x in jax.tree.leaves((after.pipeline_state.qpos, after.pipeline_state.qvel, after.obs)):
        assert np.all(np.isfinite(np.asarray(x)))


def test_controller_state_resets_with_the_episode(single):
    _, reset, step = single
    state = reset(jax.random.PRNGKey(0))
    action = jnp.concatenate([jnp.ones(12), jnp.zeros(12)])  # phi = 0.25 rad on every joint
    s1 = step(state, action)
    assert float(jnp.abs(s1.info["ctrl"].k_hat).max()) > 0  # adapting in stance
    s2 = step(s1, action)
    assert float(s2.done) == 0.0
    s3 = step(s2, action)  # time-out: new episode
    assert float(s3.done) == 1.0
    np.testing.assert_array_equal(np.asarray(s3.info["ctrl"].k_hat), 0.0)


# ---- bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(law="mpc"), r"EnvConfig\.law='mpc'"),
        (dict(episode_length=0), "episode_length"),
        (dict(command_x=(1.0, -1.0)), r"EnvConfig\.commands\.x=\(1\.0, -1\.0\)"),
        (dict(commands=dict(x=(1.0, -1.0))), r"EnvConfig\.commands\.x="),
        (dict(obs_noise=-1.0), "obs_noise"),
        (dict(command_mode="circle"), r"EnvConfig\.commands\.mode='circle'"),
        (dict(sim=dict(dt=0.0)), r"EnvConfig\.sim\.dt=0\.0: must be > 0"),
        (dict(terrain=dict(kind="moon")), r"EnvConfig\.terrain\.kind='moon'"),
        (dict(termination=dict(tilt=1.0)), r"unknown field termination\.tilt"),
        (dict(sim=3), r"sim= takes a SimConfig or a dict"),
        (dict(no_such_field=1), "unknown config field"),
    ],
)
def test_bad_config_is_a_one_line_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        A1Env(**kwargs)
    assert "\n" not in str(err.value)


def test_config_groups_flat_names_and_the_deprecated_controller_keyword(capsys):
    """EnvConfig's groups are set by dicts (some fields), by group objects (all of them) or by the
    flat names of FLAT_NAMES; `controller=` still works, with a deprecation line."""
    from envs.a1 import config as config_lib

    base = config_lib.EnvConfig()
    by_dict = config_lib.replace(base, sim=dict(dt=0.005, n_substeps=4), reward=dict(tracking_sigma=0.1))
    by_flat = config_lib.replace(base, sim_dt=0.005, n_substeps=4, reward_tracking_sigma=0.1)
    assert by_dict == by_flat
    assert (by_dict.sim.dt, by_dict.sim.n_substeps, by_dict.sim.solver_iterations) == (0.005, 4, 3)
    assert by_dict.reward.tracking_sigma == 0.1 and by_dict.reward.collision == base.reward.collision
    whole = config_lib.replace(by_dict, sim=config_lib.SimConfig(solver_iterations=7))
    assert whole.sim == config_lib.SimConfig(solver_iterations=7)  # the object replaces the group
    # a range as text (old config.json), and a terrain kind by name
    rough = config_lib.replace(base, terrain="mixed_stairs", stairs_command_x="0.3,1", curriculum=True)
    assert rough.terrain.kind == "mixed_stairs" and rough.terrain.curriculum and rough.commands.stairs_x == (0.3, 1.0)
    assert rough.heading_command  # "auto" follows the curriculum
    assert config_lib.replace(base, controller="rl2ac").law == "rl2ac"
    assert "controller= is deprecated; use law=" in capsys.readouterr().err
    for flat, (group, field) in config_lib.FLAT_NAMES.items():  # every flat name reaches its field
        assert hasattr(getattr(base, group), field), flat


def test_scan_unroll_reaches_the_substep_scan():
    """SimConfig.scan_unroll is the substep loop's lax.scan unroll (traced, not compiled: the
    arithmetic is the same, only XLA's program differs)."""
    def substep_scans(env):
        state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
        jaxpr = jax.make_jaxpr(env.step)(state, jnp.zeros(12))
        return [e.params for e in jaxpr.jaxpr.eqns if e.primitive.name == "scan"
                and e.params["length"] == env.config.sim.n_substeps]

    for unroll in (1, 2):
        env = A1Env(sim=dict(n_substeps=2, scan_unroll=unroll), **QUIET)
        (params,) = substep_scans(env)
        assert params["unroll"] == unroll
    with pytest.raises(ValueError, match=r"EnvConfig\.sim\.scan_unroll=0"):
        A1Env(sim=dict(scan_unroll=0))
