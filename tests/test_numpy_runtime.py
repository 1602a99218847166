"""The deployment path without JAX: rl2ac_jax/numpy_runtime.py against the JAX code,
eval/export.py's file and its errors, and the native MuJoCo loop (eval/native_a1.py, run by
eval/sim2sim.py) against the MJX env.

CPU, one robot; the MJX programs (env reset, env step, mjx.step) are jitted once per module.
"""

import json
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs.a1 import actuator
from envs.a1 import constants as c
from envs.a1 import disturbance as D
from envs.a1 import env as env_lib
from envs.a1 import model as a1_model
from eval import export, native_a1, policies, sim2sim
from rl2ac_jax import controller as ctrl_lib
from rl2ac_jax import numpy_runtime as rt
from rl2ac_jax import policy as policy_lib

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def flax_policy():
    """Untrained weights with a non-trivial normaliser (random mean, std in [0.5, 2], clip 3)."""
    p = policies.untrained_policy(jax.random.PRNGKey(1))
    rng = np.random.default_rng(0)
    mean = {k: jnp.asarray(rng.normal(0.0, 0.5, n), jnp.float32) for k, n in (("state", 45), ("history", 225))}
    std = {k: jnp.asarray(rng.uniform(0.5, 2.0, n), jnp.float32) for k, n in (("state", 45), ("history", 225))}
    return p.replace(obs_mean=mean, obs_std=std, obs_clip=3.0)


@pytest.fixture(scope="module")
def npz(flax_policy, tmp_path_factory):
    path = tmp_path_factory.mktemp("export") / "policy.npz"
    export.write_npz(path, export.policy_arrays(flax_policy, "test"))
    return path


# ---- the policy --------------------------------------------------------------------------------


@pytest.mark.parametrize("oracle", [False, True])
def test_numpy_policy_matches_flax(flax_policy, oracle, tmp_path):
    """100 random observations (some entries past the clip): every output within 1e-5."""
    policy = flax_policy.replace(oracle_velocity=oracle)
    path = export.write_npz(tmp_path / "p.npz", export.policy_arrays(policy, "test"))
    numpy_policy = rt.load(path)
    rng = np.random.default_rng(1)
    obs = {"state": rng.normal(0.0, 2.0, (100, 45)).astype(np.float32),
           "history": rng.normal(0.0, 2.0, (100, 225)).astype(np.float32),
           "velocity": rng.normal(0.0, 0.5, (100, 3)).astype(np.float32)}
    ref = jax.jit(policy_lib.act)(policy, {k: jnp.asarray(v) for k, v in obs.items()})
    out = numpy_policy.act(obs["state"], obs["history"], velocity=obs["velocity"])
    nobs = (obs["history"] - np.asarray(policy.obs_mean["history"])) / np.asarray(policy.obs_std["history"])
    assert np.mean(np.abs(nobs) > 3.0) > 0.05  # the clip binds on some inputs
    for name in ("action", "q_ref", "q_r", "v_hat", "z"):
        expected = np.asarray(getattr(ref, name))
        assert getattr(out, name).shape == expected.shape
        assert np.max(np.abs(getattr(out, name) - expected)) <= 1e-5, name
    assert np.std(np.asarray(ref.action)) > 0.05  # the outputs are not trivially equal
    # one observation at a time gives the same numbers (the robot calls it unbatched)
    one = numpy_policy.act(obs["state"][7], obs["history"][7], velocity=obs["velocity"][7])
    np.testing.assert_allclose(one.action, out.action[7], atol=1e-6)
    if oracle:  # the actor reads the velocity, not v_hat
        other = numpy_policy.act(obs["state"], obs["history"], velocity=obs["velocity"] + 1.0)
        assert np.max(np.abs(other.action - out.action)) > 1e-3
        with pytest.raises(ValueError, match="oracle_velocity"):
            numpy_policy.act(obs["state"], obs["history"])


def test_export_cli_writes_the_meta(tmp_path, capsys):
    out = tmp_path / "sub" / "untrained.npz"
    assert export.main(["--checkpoint", "untrained", "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert not list(out.parent.glob("*.tmp"))  # the temporary file was renamed
    with np.load(out, allow_pickle=False) as f:
        meta = json.loads(str(f[rt.META_KEY][()]))
        assert f["encoder.0.kernel"].dtype == np.float32
    assert meta["encoder_layers"] == [225, 128, 64, 47] and meta["actor_layers"] == [64, 512, 256, 128, 12]
    assert meta["activation"] == "elu" and meta["latent_size"] == 16 and meta["oracle_velocity"] is False
    assert meta["v_hat_scale"] == policy_lib.V_HAT_SCALE and meta["obs_clip"] is None
    env = meta["env"]
    assert (env["kp"], env["kd"], env["torque_limit"], env["action_scale"]) == (c.KP, c.KD, c.TORQUE_LIMIT, c.ACTION_SCALE)
    assert env["command_scale"] == list(env_lib.COMMAND_SCALE) and env["history"] == env_lib.HISTORY
    np.testing.assert_allclose(rt.load(out).q_default, c.Q_DEFAULT, atol=1e-7)


def test_export_cli_bad_checkpoint_is_one_line(tmp_path, capsys):
    assert export.main(["--checkpoint", str(tmp_path / "nothing"), "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "nothing" in err
    assert not (tmp_path / "x.npz").exists()


def _rewrite(npz, tmp_path, change):
    with np.load(npz, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    change(arrays)
    return export.write_npz(tmp_path / "bad.npz", arrays)


@pytest.mark.parametrize("case", ["missing", "shape", "meta"])
def test_bad_file_gives_a_one_line_error(npz, tmp_path, case, capsys):
    if case == "missing":
        bad = _rewrite(npz, tmp_path, lambda a: a.pop("actor.2.bias"))
        expect = ["actor.2.bias", "missing", "(128,)"]
    elif case == "shape":
        bad = _rewrite(npz, tmp_path, lambda a: a.update({"encoder.1.kernel": np.zeros((128, 32), np.float32)}))
        expect = ["encoder.1.kernel", "(128, 32)", "expected (128, 64)"]
    else:
        bad = _rewrite(npz, tmp_path, lambda a: a.pop(rt.META_KEY))
        expect = [rt.META_KEY, "missing"]
    with pytest.raises(ValueError) as info:
        rt.load(bad)
    msg = str(info.value)
    assert "\n" not in msg and "re-export" in msg and str(bad) in msg, msg
    for part in expect:
        assert part in msg, (part, msg)
    # the sim-to-sim CLI passes it on as one line
    assert sim2sim.main(["--checkpoint", str(bad), "--seconds", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and expect[0] in err


def test_numpy_runtime_imports_no_jax():
    code = ("import sys; import rl2ac_jax.numpy_runtime; "
            "bad = [m for m in ('jax', 'flax', 'brax', 'mujoco') if m in sys.modules]; assert not bad, bad")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]


# ---- the controller ----------------------------------------------------------------------------


def _trajectory(n_steps: int = 2000, seed: int = 0) -> dict:
    """Random substep inputs [T, 12]: targets, references, joints (now and then far from the target),
    measured torque, stance that switches per leg (random period and phase, as gaits do)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps)[:, None]
    action = c.Q_DEFAULT + 0.3 * np.sin(2 * np.pi * t / 400 + rng.uniform(0, 6, 12)) + rng.normal(0, 0.02, (n_steps, 12))
    q_ref = action - rng.normal(0.0, 0.08, (n_steps, 12))
    q = q_ref + rng.normal(0.0, 0.05, (n_steps, 12))
    q[::97] -= 1.5  # now and then a target 1.5 rad away: Kp x 1.5 = 45 Nm, past the 33.5 Nm limit
    qd = rng.normal(0.0, 2.0, (n_steps, 12))
    tau_measured = rng.normal(0.0, 8.0, (n_steps, 12))
    period, offset = rng.integers(150, 400, 4), rng.integers(0, 400, 4)
    leg = ((t + offset) % period) < 0.6 * period  # [T, 4]
    stance = np.repeat(leg, 3, axis=1).astype(np.float64)
    return dict(action=action, q_ref=q_ref, q=q, qd=qd, tau_measured=tau_measured, stance=stance)


def _rel(x, ref) -> float:
    return float(np.max(np.abs(np.asarray(x, np.float64) - np.asarray(ref, np.float64))) / np.max(np.abs(ref)))


def _jax_trajectory(params, inputs, dtype):
    """controller.step in a jitted lax.scan over the inputs, in dtype; (tau, K_hat, Gamma, tau_comp) [T, ...]."""

    def body(state, x):
        state, tau = ctrl_lib.step(params, state, x["action"], x["q_ref"], x["q"], x["qd"], x["tau_measured"],
                                   x["stance"])
        return state, (tau, state.k_hat, state.gamma, state.tau_comp)

    xs = {k: jnp.asarray(v, dtype) for k, v in inputs.items()}
    state = jax.tree.map(lambda x: x.astype(dtype), ctrl_lib.init(params, 12))
    _, out = jax.jit(lambda s: jax.lax.scan(body, s, xs))(state)
    return [np.asarray(x) for x in out]


@pytest.mark.parametrize("variant, sigma", [("diagonal", 0.0), ("full", 0.0), ("diagonal", 0.5)])
def test_numpy_rl2ac_matches_jax_over_2000_substeps(variant, sigma):
    """The same 2000 substeps through controller.step (JAX) and numpy_runtime (float64).

    Against JAX in float64 (jax.enable_x64): the same equations, so <= 1e-5 relative (measured
    <= 8e-16). Against JAX in float32, as the env runs it: float32 rounding accumulated in K_hat
    and Gamma, measured 1.2e-5 (both variants), so <= 1e-4. Relative = max |difference| / max
    |JAX value| over the whole trajectory.
    """
    settings = dict(kp=c.KP, kd=c.KD, kappa=1.2, lambda0=3.0, k0=20.0, gamma0=1.0, dt=0.001, tau_limit=c.TORQUE_LIMIT,
                    sigma=sigma, variant=variant)
    params = ctrl_lib.Params(**settings)
    inputs = _trajectory()
    assert 0.3 < inputs["stance"].mean() < 0.8 and np.abs(np.diff(inputs["stance"], axis=0)).sum() > 20
    with jax.enable_x64(True):
        tau_j, k_j, g_j, comp_j = _jax_trajectory(params, inputs, jnp.float64)
    assert k_j.dtype == np.float64
    ref32 = _jax_trajectory(params, inputs, jnp.float32)
    assert ref32[0].dtype == np.float32

    rl2ac = rt.RL2AC(rt.ControllerParams(**settings))
    out = {"tau": [], "k_hat": [], "gamma": [], "tau_comp": []}
    for i in range(len(inputs["action"])):
        tau = rl2ac.step(*(inputs[k][i] for k in ("action", "q_ref", "q", "qd", "tau_measured", "stance")))
        out["tau"].append(tau)
        out["k_hat"].append(rl2ac.state.k_hat)
        out["gamma"].append(rl2ac.state.gamma)
        out["tau_comp"].append(rl2ac.state.tau_comp)
    out = {k: np.stack(v) for k, v in out.items()}

    for name, ref, ref_32 in zip(("tau", "k_hat", "gamma", "tau_comp"), (tau_j, k_j, g_j, comp_j), ref32):
        assert out[name].shape == ref.shape == ref_32.shape, name
        assert _rel(out[name], ref) <= 1e-5, (name, _rel(out[name], ref))
        assert _rel(out[name], ref_32) <= 1e-4, (name, _rel(out[name], ref_32))
    # the run exercises the law: K_hat moved, Gamma forgot and stayed under k0, tau hit the limit
    assert np.max(np.abs(k_j[-1])) > 0.05
    assert np.all(np.abs(np.asarray(out["tau"])) <= c.TORQUE_LIMIT) and np.mean(np.abs(out["tau"]) == c.TORQUE_LIMIT) > 0
    norm = np.abs(out["gamma"]) if variant == "diagonal" else np.linalg.norm(out["gamma"], axis=(1, 2))
    assert np.all(norm < 20.0) and np.std(norm) > 1e-3
    # swing joints receive no compensation
    np.testing.assert_array_equal(out["tau_comp"][inputs["stance"] == 0], 0.0)


def test_controller_params_check_like_jax():
    with pytest.raises(ValueError, match="lambda0"):
        rt.ControllerParams(lambda0=2000.0)
    with pytest.raises(ValueError, match="variant"):
        rt.ControllerParams(variant="block")
    for bad in (dict(gamma0=25.0), dict(gamma0=-1.0), dict(kd=0.0), dict(tau_limit=-1.0), dict(sigma=-1.0)):
        with pytest.raises(ValueError):
            rt.ControllerParams(**bad)
        with pytest.raises(ValueError):
            ctrl_lib.Params(**bad)
    with pytest.raises(ValueError, match="Frobenius"):
        rt.controller_init(rt.ControllerParams(gamma0=6.0, variant="full"))  # 6 sqrt(12) > 20
    with pytest.raises(ValueError, match="Frobenius"):
        ctrl_lib.init(ctrl_lib.Params(gamma0=6.0, variant="full"), 12)


def test_actuator_model_matches_env():
    rng = np.random.default_rng(2)
    tau, qd = rng.normal(0, 30, 12), rng.normal(0, 1, 12)
    strength, fric, damp = rng.uniform(0.8, 1.1, 12), rng.uniform(0, 1, 12), rng.uniform(0, 0.1, 12)
    ref = actuator.deliver(*(jnp.asarray(x, jnp.float32) for x in (tau, qd, strength, fric, damp)), c.TORQUE_LIMIT)
    np.testing.assert_allclose(native_a1.deliver(tau, qd, strength, fric, damp, c.TORQUE_LIMIT), ref, rtol=1e-5, atol=1e-5)


# ---- sim-to-sim against the MJX env ------------------------------------------------------------

# payload, external joint torques, a push, friction, damping and weak motors at once
DIST = D.payload(5.0, (0.02, -0.01, 0.03)).replace(
    joint_torque=jnp.asarray([3.0, -2.0, 1.0] + [0.0] * 6 + [0.0, 1.5, -1.0], jnp.float32),
    push_force=jnp.asarray([8.0, -5.0, 0.0], jnp.float32), joint_friction=jnp.full(12, 0.2, jnp.float32),
    joint_damping=jnp.full(12, 0.02, jnp.float32), motor_strength=jnp.full(12, 0.95, jnp.float32))
COMMAND = (0.5, 0.0, 0.1)


@pytest.fixture(scope="module")
def mjx_env():
    env = env_lib.A1Env(law="rl2ac", obs_noise=0.0, auto_reset=False)
    model = a1_model.add_payload(env.mjx_model, DIST.payload_mass, DIST.payload_offset)
    reset = jax.jit(lambda m, k: env.reset_with_model(m, k, DIST, command=jnp.asarray(COMMAND, jnp.float32)))
    return env, model, reset(model, jax.random.PRNGKey(3)), jax.jit(env.step_with_model)


@pytest.fixture(scope="module")
def numpy_policy(npz):
    return rt.load(npz)


def _loop(policy, env, start):
    p = env.ctrl_params  # the env's own settings of its law
    settings = dict(kappa=p.kappa, lambda0=p.lambda0, k0=p.k0) if env.config.law == "rl2ac" else {}
    return native_a1.Loop(policy, native_a1.numpy_disturbance(DIST), start, adapt=1.0, obs_noise=0.0, cfg=env.config,
                          settings=settings, law=env.config.law)


def test_native_obs_matches_env_reset(mjx_env, numpy_policy):
    env, _, state, _ = mjx_env
    loop = _loop(numpy_policy, env, native_a1.start_from_env(state))
    assert np.max(np.abs(loop.history.flat - np.asarray(state.obs["history"]))) <= 1e-4
    assert np.max(np.abs(loop.history.newest - np.asarray(state.obs["state"]))) <= 1e-4
    assert np.abs(np.asarray(state.obs["state"])[9:21]).max() > 0.01  # joint noise: q - q_default is not 0


def _standing(mj_model, seconds=0.5):
    """MuJoCo C: PD to Q_DEFAULT from the home keyframe, then a random twist and joint speeds."""
    d = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, d, mj_model.key(c.HOME_KEYFRAME).id)
    for _ in range(int(seconds / c.SIM_DT)):
        d.ctrl[:] = np.clip(c.KP * (c.Q_DEFAULT - d.qpos[7:]) - c.KD * d.qvel[6:], -c.TORQUE_LIMIT, c.TORQUE_LIMIT)
        mujoco.mj_step(mj_model, d)
    rng = np.random.default_rng(0)
    qvel = d.qvel.copy()
    qvel[0:6] += rng.uniform(-0.1, 0.1, 6)
    qvel[6:18] += rng.uniform(-0.5, 0.5, 12)
    return d.qpos.copy(), qvel


def _one_policy_step(mjx_env, numpy_policy):
    """From _standing under DIST: one policy step in the MJX env and in the native loop, the same
    policy action; (loop, its record, the env's new state, the state before)."""
    env, model, state, step = mjx_env
    qpos, qvel = _standing(env.mj_model)
    data = jax.jit(mjx.forward)(model, state.pipeline_state.replace(
        qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(qvel, jnp.float32)))  # contacts of this state
    obs = env._policy_obs(data.qpos, data.qvel, state.info["command"], jnp.zeros(12))
    loop = _loop(numpy_policy, env, native_a1.start_from_env(state.replace(pipeline_state=data)))
    assert np.max(np.abs(loop.history.newest - np.asarray(obs))) <= 1e-4  # the native o_t of this state
    # older frames made distinct, in both, so that the stacking order shows after the step
    older = np.random.default_rng(5).normal(0.0, 0.3, (env_lib.HISTORY - 1, 45)).astype(np.float32)
    history = jnp.concatenate([obs[None], obs[None] + older], axis=0)
    loop.history.frames = np.asarray(history)
    state = state.replace(pipeline_state=data, info={**state.info, "history": history})

    raw, a, q_ref = loop.act()
    out = numpy_policy.act(loop.history.newest, loop.history.flat)
    new = step(model, state, jnp.asarray(np.concatenate([out.action, out.q_r]), jnp.float32))
    rec = loop.step(raw, a, q_ref)
    d = new.pipeline_state
    np.testing.assert_array_equal(rec["contact"], a1_model.foot_contact(model, d))
    assert rec["contact"].sum() == 4
    assert np.abs(np.asarray(d.qpos) - qpos).max() > 0.01  # the robot moved
    return loop, rec, new


def test_one_policy_step_matches_mjx_env(mjx_env, numpy_policy):
    """Standing on four feet (RL2AC adapting in stance) under DIST: one 20-substep policy step in
    the MJX env and in sim2sim's native loop, the same policy action.

    Measured: qpos 4e-5, qvel 4e-3 (rad/s, of 2.4), history 2e-4, delivered torque 3e-3 Nm,
    K_hat 8e-6 (of 0.31), Gamma 6e-7: float32 MJX vs float64 C over 20 contact substeps (Newton,
    measured at 1 iteration; the default is now 3); the native loop alone, started 1e-7 away, already moves qvel by 4e-5. The
    tolerances are 2.5-6x those (K_hat and Gamma: the law sees the same phi, s and eps).
    """
    loop, rec, new = _one_policy_step(mjx_env, numpy_policy)
    d, ctrl = new.pipeline_state, new.info["ctrl"]
    np.testing.assert_allclose(loop.sim.data.qpos, d.qpos, atol=2e-4)
    np.testing.assert_allclose(loop.sim.data.qvel, d.qvel, atol=1e-2)
    np.testing.assert_allclose(loop.history.flat, new.obs["history"], atol=1e-3)
    np.testing.assert_allclose(loop.tau_meas, new.info["tau_meas"], atol=1e-2)
    np.testing.assert_allclose(loop.ctrl.state.k_hat, ctrl.k_hat, atol=5e-5)
    np.testing.assert_allclose(loop.ctrl.state.gamma, ctrl.gamma, atol=5e-6)
    assert np.abs(np.asarray(ctrl.k_hat)).max() > 0.01  # it did adapt


def test_one_policy_step_of_the_dob_matches_mjx_env(numpy_policy):
    """The same step with the env's dob_now (the observer, its reference for now, J_n from the
    exported file) against sim2sim's loop with the numpy DOB: the same motion, estimate and
    compensation. Tolerances as RL2AC's; the estimate's 1e-2 Nm is the delivered torque's.

    At the env's w_c 5 the untrained policy's first step drives the estimate to 3.6 Nm and, at the
    env's 3 Newton iterations, the two agree to 1.1e-4 rad/s in qvel (measured). At w_c 30 (the
    default until 2026-12-21) the same step saturated the observer (|d_hat| = d_max = 15 Nm), and
    MJX's and MuJoCo C's unconverged contact solves then parted by 0.14 rad/s (the laws agreed to
    2e-6 Nm on the native loop's inputs); at 30 iterations they agreed to 6e-5 rad/s."""
    env = env_lib.A1Env(law="dob_now", obs_noise=0.0, auto_reset=False)
    model = a1_model.add_payload(env.mjx_model, DIST.payload_mass, DIST.payload_offset)
    reset = jax.jit(lambda m, k: env.reset_with_model(m, k, DIST, command=jnp.asarray(COMMAND, jnp.float32)))
    loop, rec, new = _one_policy_step((env, model, reset(model, jax.random.PRNGKey(3)), jax.jit(env.step_with_model)),
                                      numpy_policy)
    d, ctrl = new.pipeline_state, new.info["ctrl"]
    assert isinstance(loop.ctrl, rt.DOB) and loop.ctrl.params.reference == "now"
    np.testing.assert_allclose(loop.sim.data.qpos, d.qpos, atol=2e-4)
    np.testing.assert_allclose(loop.sim.data.qvel, d.qvel, atol=1e-2)
    np.testing.assert_allclose(loop.tau_meas, new.info["tau_meas"], atol=1e-2)
    np.testing.assert_allclose(loop.ctrl.state.d_hat, ctrl.d_hat, atol=1e-2)
    np.testing.assert_allclose(rec["tau_comp"], ctrl.tau_comp, atol=1e-2)
    assert np.abs(np.asarray(ctrl.tau_comp)).max() > 0.1  # it did compensate
    assert np.all(rec["k_hat"] == 0.0)


def test_one_mjx_step_matches_one_mujoco_c_step():
    """From a standing state with four foot contacts and a random twist, ctrl = PD: mjx.step vs
    mj_step (the MJCF's Newton, 3 iterations, 5 line-search steps, pyramidal cone).

    Measured: qpos 7e-8, qvel 4e-6 (rad/s; the step changes qvel by 0.057), qacc 4e-3 (of 57):
    float32 MJX vs float64 C (measured at one Newton iteration, before the default became 3). Tolerances: qpos 1e-6, qvel 1e-4,
    qacc 0.04 (about 1e-3 relative, as tests/test_a1_model.py's 0.02 for qacc alone).
    """
    mj_model = a1_model.load_mj_model()
    qpos, qvel = _standing(mj_model)
    d = mujoco.MjData(mj_model)
    d.qpos[:], d.qvel[:] = qpos, qvel
    d.ctrl[:] = np.clip(c.KP * (c.Q_DEFAULT - qpos[7:]) - c.KD * qvel[6:], -c.TORQUE_LIMIT, c.TORQUE_LIMIT)
    mujoco.mj_forward(mj_model, d)
    d_mjx = mjx.put_data(mj_model, d)
    out = jax.jit(mjx.step)(a1_model.load_mjx_model(mj_model), d_mjx)
    mujoco.mj_step(mj_model, d)
    assert d.ncon >= 4  # the feet touch
    np.testing.assert_allclose(out.qpos, d.qpos, atol=1e-6)
    np.testing.assert_allclose(out.qvel, d.qvel, atol=1e-4)
    np.testing.assert_allclose(out.qacc, d.qacc, atol=0.04)
    assert np.abs(d.qvel - qvel).max() > 1e-3  # the step changed the velocities


def test_history_is_newest_first():
    o = np.arange(5 * 45, dtype=np.float32).reshape(5, 45)
    h = rt.History(o[0], length=5)
    np.testing.assert_array_equal(h.flat, np.tile(o[0], 5))  # reset: H copies (the env's reset)
    h.push(o[1])
    h.push(o[2])
    np.testing.assert_array_equal(h.flat, np.concatenate([o[2], o[1], o[0], o[0], o[0]]))
    np.testing.assert_array_equal(h.newest, o[2])


def test_native_fall_rules_are_the_envs_and_sim2sim_takes_the_evaluations():
    """MuJoCo C's fall rules are the env's for the same EnvConfig (termination.rule_names); a trunk
    origin at 0.10 m is down under the training rule (0.12 m) and not under the evaluation's."""
    from envs.a1 import termination
    from eval import native_a1, programs

    nodist = native_a1.numpy_disturbance(D.none())
    for config in (programs.eval_config("rl2ac"), programs.eval_config("rl2ac", fall_height=0.12)):
        sim = native_a1.NativeA1(nodist, config)
        mujoco.mj_resetDataKeyframe(sim.model, sim.data, 0)
        sim.data.qpos[2] = 0.10
        mujoco.mj_forward(sim.model, sim.data)
        rules = sim.fall_rules()
        assert tuple(rules) == termination.rule_names(config)
        assert rules.get("height", False) == (config.termination.fall_height > 0)
    assert programs.eval_config("rl2ac").termination.fall_height == programs.EVAL_FALL_HEIGHT == 0.0


def test_sim2sim_run_untrained_is_finite(numpy_policy, tmp_path, capsys):
    payload = sim2sim.run(numpy_policy, "heavy_load", seconds=0.2, label="test")
    assert payload["settings"]["fall_height"] == 0.0  # the evaluation's rule, as python -m eval
    assert sim2sim.run(numpy_policy, "heavy_load", seconds=0.04, fall_height=0.12)["settings"]["fall_height"] == 0.12
    rows = payload["rows"]
    assert [r["mode"] for r in rows] == ["baseline", "proposed"]
    for r in rows:
        for k in ("vx", "fall", "mean_vx", "tracking_error", "fall_rate", "lateral_deviation", "yaw_drift", "height_gain"):
            assert np.isfinite(r[k]), k
        assert len(r["gait_frequency"]) == 4 and len(r["joint_amplitude"]) == 12
        assert r["num_robots"] == 1 and r["simulator"] == "mujoco-c"
    s = payload["settings"]
    assert s["policy_step_us"] > 0 and s["controller_step_us"] > 0
    # the CLI writes the same rows (untrained: the policy built as `python -m eval` builds it)
    out = tmp_path / "m.json"
    assert sim2sim.main(["--checkpoint", "untrained", "--seconds", "0.2", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["rows"][0]["mode"] == "original" and np.isfinite(res["rows"][0]["vx"])
    # the numpy runtime's other laws as modes; an unknown one is a one-line error naming them
    laws = sim2sim.run(numpy_policy, "leg_torque", modes=["integral_now", "dob_now"], seconds=0.2, label="test")
    assert [r["mode"] for r in laws["rows"]] == ["integral_now", "dob_now"]
    assert all(np.isfinite(r["mean_vx"]) and np.isfinite(r["tracking_error"]) for r in laws["rows"])
    modes = "original, baseline, proposed, integral_now, dob, dob_now"
    with pytest.raises(ValueError, match=rf"^unknown mode 'pi'; choose from {modes}$"):
        sim2sim.run(numpy_policy, "leg_torque", modes=["pi"], seconds=0.2)
    # --law-settings reach the law of each mode that has them (here the DOB's, not integral_now's)
    tuned = sim2sim.run(numpy_policy, "leg_torque", modes=["integral_now", "dob_now"], seconds=0.2, label="test",
                        law_settings={"cutoff": 5.0, "inertia_scale": 0.0})
    assert tuned["rows"][0]["mean_vx"] == laws["rows"][0]["mean_vx"]
    assert tuned["rows"][1]["tracking_error"] != laws["rows"][1]["tracking_error"]
    assert tuned["settings"]["law_settings"] == {"cutoff": 5.0, "inertia_scale": 0.0}
    # MODE:KEY sets one mode only, after the unscoped keys: dob_now as tuned above, dob at w_c 80
    scoped = sim2sim.run(numpy_policy, "leg_torque", modes=["dob", "dob_now"], seconds=0.2, label="test",
                         law_settings={"cutoff": 80.0, "dob_now:cutoff": 5.0, "dob_now:inertia_scale": 0.0})
    dob80 = sim2sim.run(numpy_policy, "leg_torque", modes=["dob"], seconds=0.2, label="test",
                        law_settings={"cutoff": 80.0})
    assert scoped["rows"][0]["tracking_error"] == dob80["rows"][0]["tracking_error"]
    assert scoped["rows"][1]["tracking_error"] == tuned["rows"][1]["tracking_error"]
    with pytest.raises(ValueError, match=r"^--law-settings 'dob:cutoff': 'dob' is not one of the chosen law modes "
                                         r"\['integral_now'\]; add it to --modes or drop the prefix$"):
        sim2sim.run(numpy_policy, "leg_torque", modes=["integral_now"], seconds=0.2, law_settings={"dob:cutoff": 5.0})
    with pytest.raises(ValueError, match=r"^--law-settings 'dob:ki' is a setting of none of the modes \['dob'\]"):
        sim2sim.run(numpy_policy, "leg_torque", modes=["dob"], seconds=0.2, law_settings={"dob:ki": 5.0})
    capsys.readouterr()
    assert sim2sim.main(["--checkpoint", "untrained", "--seconds", "0.2", "--modes", "dob", "--law-settings", "ki=5"]) == 2
    assert capsys.readouterr().err == ("error: --law-settings 'ki' is a setting of none of the modes ['dob']; "
                                       "choose from cutoff, d_max, inertia, inertia_scale, nominal_load\n")
    assert sim2sim.main(["--checkpoint", "untrained", "--seconds", "0.2", "--law-settings", "cutoff"]) == 2
    assert capsys.readouterr().err == "error: --law-settings 'cutoff': must be KEY=NUMBER, e.g. cutoff=5\n"


def test_viewer_without_display_is_one_line(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert sim2sim.main(["--checkpoint", "untrained", "--viewer"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --viewer needs a display") and "\n" not in err


def test_sim2sim_payload_is_the_envs(mjx_env):
    """NativeA1 puts the env's add_payload fields into the MjModel (plus mj_setConst)."""
    _, model, _, _ = mjx_env
    sim = native_a1.NativeA1(native_a1.numpy_disturbance(DIST))
    for f in a1_model.PAYLOAD_FIELDS:
        np.testing.assert_allclose(getattr(sim.model, f), getattr(model, f), rtol=1e-5, atol=1e-6)
    assert sim.model.body_mass.sum() == pytest.approx(c.MASS_TOTAL + 5.0, abs=1e-5)


def _compare_law(module, params, law, inputs, fields, rtol=1e-6) -> dict:
    """A numpy-runtime law (`law`, a _Loop) against `module.step` (jitted scan, float64) on the same
    substep inputs [T, 12]: the torque and the state `fields` agree within rtol (relative to the
    largest); returns the numpy side's {"tau", *fields: [T, 12]}."""

    def body(state, x):
        state, tau = module.step(params, state, x["action"], x["q_ref"], x["q"], x["qd"], x["tau_measured"],
                                 x["stance"])
        return state, (tau,) + tuple(getattr(state, f) for f in fields)

    with jax.enable_x64(True):
        xs = {k: jnp.asarray(v, jnp.float64) for k, v in inputs.items()}
        s0 = jax.tree.map(lambda x: x.astype(jnp.float64), module.init(params, 12))
        _, ref = jax.jit(lambda s: jax.lax.scan(body, s, xs))(s0)
    names = ("tau",) + tuple(fields)
    out = {n: [] for n in names}
    for i in range(len(inputs["q"])):
        out["tau"].append(law.step(*(inputs[k][i] for k in ("action", "q_ref", "q", "qd", "tau_measured", "stance"))))
        for f in fields:
            out[f].append(getattr(law.state, f))
    out = {n: np.stack(v) for n, v in out.items()}
    for name, r in zip(names, ref):
        r = np.asarray(r)
        assert out[name].shape == r.shape and _rel(out[name], r) <= rtol, (name, _rel(out[name], r))
    return out


@pytest.mark.parametrize("error, swing_leak", [("q_ref_now", 0.0), ("q_ref", 0.0), ("q_ref_now", 20.0)])
def test_numpy_integral_matches_jax_over_2000_substeps(error, swing_leak):
    """numpy_runtime.Integral against rl2ac_jax.integral.step (jitted scan, float64), q_ref held
    for 20 substeps as the env holds it: the same torque, integral and compensation (<= 1e-6
    relative), the anti-windup bound reached, and nothing in swing."""
    from rl2ac_jax import integral

    settings = dict(kp=c.KP, kd=c.KD, ki=200.0, tau_i_max=5.0, dt=0.001, policy_dt=0.02, tau_limit=c.TORQUE_LIMIT,
                    error=error, swing_leak=swing_leak)
    inputs = _trajectory(seed=3)
    held = (np.arange(2000) // 20) * 20
    inputs["q_ref"] = inputs["q_ref"][held]  # one prediction per policy step
    law = rt.Integral(rt.IntegralParams(**settings))
    out = _compare_law(integral, integral.Params(**settings), law, inputs, ("xi", "tau_comp"))
    comp = out["tau_comp"]
    assert np.all(comp[inputs["stance"] == 0] == 0.0)
    # held, the integral winds up to its bound over the stances; leaking in swing, it does not
    assert np.isclose(np.abs(comp).max(), 5.0) if swing_leak == 0 else np.abs(comp).max() < 4.9
    with pytest.raises(ValueError, match=r"^IntegralParams.error='now': must be one of"):
        rt.IntegralParams(error="now")
    with pytest.raises(ValueError, match=r"^IntegralParams.ki=0.0: must be > 0$"):
        rt.IntegralParams(ki=0.0)


@pytest.mark.parametrize("reference, inertia_scale", [("q_ref", 1.0), ("now", 1.0), ("now", 0.0)])
def test_numpy_dob_matches_jax_over_2000_substeps(reference, inertia_scale):
    """numpy_runtime.DOB against rl2ac_jax.dob.step (jitted scan, float64), q_ref held for 20
    substeps as the env holds it, with the A1's J_n: the same torque, estimate and compensation
    (<= 1e-6 relative), the bound |d_hat| <= d_max reached, and nothing in swing."""
    from rl2ac_jax import dob

    jn = a1_model.nominal_inertia(a1_model.load_mj_model()).astype(np.float64)
    settings = dict(kp=c.KP, kd=c.KD, inertia=jn, inertia_scale=inertia_scale, cutoff=40.0, d_max=6.0, dt=0.001,
                    policy_dt=0.02, tau_limit=c.TORQUE_LIMIT, reference=reference)
    inputs = _trajectory(seed=5)
    inputs["q_ref"] = inputs["q_ref"][(np.arange(2000) // 20) * 20]  # one prediction per policy step
    law = rt.DOB(rt.DOBParams(**settings))
    out = _compare_law(dob, dob.Params(**settings), law, inputs, ("d_hat", "tau_comp"))
    comp = out["tau_comp"]
    assert np.all(comp[inputs["stance"] == 0] == 0.0)
    assert np.isclose(np.abs(out["d_hat"]).max(), 6.0)
    law.reset()
    assert np.all(law.state.p == 0) and not law.state.primed


def test_numpy_dob_params_from_the_exported_file(npz):
    """dob_params takes J_n from the file's meta (the A1's mass matrix diagonal at home); a file
    without it, or a bad setting, is a one-line error."""
    policy = rt.load(npz)
    p = rt.dob_params(policy.meta, cutoff=10.0, inertia_scale=0.0)
    np.testing.assert_allclose(p.inertia, a1_model.nominal_inertia(a1_model.load_mj_model()), rtol=1e-6)
    assert (p.kp, p.kd, p.dt, p.tau_limit, p.cutoff) == (c.KP, c.KD, c.SIM_DT, c.TORQUE_LIMIT, 10.0)
    # the runtime's own defaults are the env's (two literals: numpy_runtime imports no env code)
    d = rt.dob_params(policy.meta)
    assert (d.cutoff, d.d_max, d.inertia_scale) == (c.DOB_CUTOFF, c.DOB_D_MAX, 1.0)
    old = json.loads(json.dumps(policy.meta))
    del old["env"]["nominal_inertia"]
    with pytest.raises(rt.PolicyFileError, match=r"^policy file: meta has no 'nominal_inertia'.*re-export"):
        rt.dob_params(old)
    assert rt.dob_params(old, inertia=0.03).inertia == 0.03
    with pytest.raises(ValueError, match=r"^DOBParams.cutoff=2000.0: cutoff \* dt must be <= 1"):
        rt.dob_params(policy.meta, cutoff=2000.0)
    with pytest.raises(ValueError, match=r"^DOBParams.inertia_scale=-1.0: must be >= 0"):
        rt.dob_params(policy.meta, inertia_scale=-1.0)
    with pytest.raises(ValueError, match=r"^DOBParams.reference='next': must be one of"):
        rt.dob_params(policy.meta, reference="next")


def test_sim2sim_hip_mirrored_leg_torque_is_the_sweeps():
    """sim2sim's leg_torque_hip_mirrored is the sweeps' rf_torque_hip_mirrored: the RF leg's torque
    with the hip part's sign flipped, nothing else."""
    from eval import experiments

    paper, mirrored = (np.asarray(sim2sim.DISTURBANCES[k][0]().joint_torque)
                       for k in ("leg_torque", "leg_torque_hip_mirrored"))
    sweep = next(cd for cd in experiments.leg_torque() if cd.name == "rf_torque_hip_mirrored")
    np.testing.assert_array_equal(mirrored, np.asarray(sweep.disturbance.joint_torque))
    assert mirrored[0] == -paper[0] != 0 and np.array_equal(mirrored[1:], paper[1:])
