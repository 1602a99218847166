"""The env's 1 kHz law as an object (rl2ac_jax/laws.py): every law runs in the env,
stance gating is the law's, the action layout comes from it, and bad choices are one-line errors.

CPU: the sweeps' own rollout of each law (eval/programs.py; the chunk of 32 robots and the 5
policy steps of every test sweep, so tests/test_sweep_modes.py's programs serve these), driven by
a policy whose output is constant, from standing robots or robots lifted into the air.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SWEEP_CHUNK, SWEEP_SECONDS
from constant_policy import constant_policy

from envs.a1 import constants as c
from envs.a1 import disturbance as D
from envs.a1 import model as a1_model
from envs.a1.env import A1Env
from eval import batch as batch_lib
from eval import programs
from rl2ac_jax import controller as C
from rl2ac_jax import integral, laws

QUIET = dict(randomize_actuator=False, obs_noise=0.0, init_joint_noise=0.0, auto_reset=False)
OFFSET = 0.1  # rad: q_r - q_default the "policy" sends, so phi = a - q_ref and q_ref - q are nonzero
POLICY = constant_policy(np.zeros(12, np.float32), np.full(12, OFFSET, np.float32))  # a = q_default


def _run(name, z=None):
    """(env, final State [32]) of the sweeps' rollout of law `name` (every robot adapting, no
    disturbance); z: trunk height every robot is lifted to (into the air) before the rollout."""
    config = programs.eval_config(name)
    env = programs.env(config)
    rows = [batch_lib.Row(group=0, disturbance=D.none(), adapt=True, robot=i) for i in range(SWEEP_CHUNK)]
    batch = batch_lib.build(env, rows)
    program = programs.compiled(config, batch, int(round(SWEEP_SECONDS / env.dt)))
    state = program.start(batch)
    if z is not None:
        # lifted: the first substep's stance reads the contacts of the reset's collision pass,
        # marked "none" here, so the lifted feet are not taken for stance
        d = state.pipeline_state
        impl = d._impl
        d = d.replace(qpos=d.qpos.at[:, 2].set(z),
                      _impl=impl.replace(contact=impl.contact.replace(dist=jnp.ones_like(impl.contact.dist))))
        state = state.replace(pipeline_state=d)
    final, _ = program.rollout(POLICY, batch.model, state)
    return env, final


def test_action_layout_and_state_come_from_the_law():
    sizes = {name: A1Env(law=name, **QUIET).action_size for name in laws.NAMES}
    assert sizes == {"pd": 12, "rl2ac": 24, "rl2ac_ungated": 24, "integral": 24, "integral_now": 24, "dob": 24,
                     "dob_now": 24}
    assert isinstance(A1Env(law="integral", **QUIET).ctrl_params, integral.Params)
    env = A1Env(law="dob", **QUIET)
    np.testing.assert_allclose(np.asarray(env.ctrl_params.inertia), a1_model.nominal_inertia(env.mj_model))
    assert np.all((0.01 < env.ctrl_params.inertia) & (env.ctrl_params.inertia < 0.2))  # kg m^2, armature 0.01 + links


def test_nominal_inertia_is_the_mass_matrix_diagonal():
    import mujoco

    m = a1_model.load_mj_model()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(c.HOME_KEYFRAME).id)
    mujoco.mj_forward(m, d)
    # M e_j by inverse dynamics without contacts or gravity: qfrc_inverse(qacc = e_j) with qvel = 0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_GRAVITY
    jn = a1_model.nominal_inertia(m)
    for j in (0, 4, 11):
        d.qacc[:] = 0.0
        d.qacc[6 + j] = 1.0
        mujoco.mj_inverse(m, d)
        np.testing.assert_allclose(d.qfrc_inverse[6 + j], jn[j], rtol=1e-4)


def test_gated_laws_do_nothing_in_the_air_ungated_rl2ac_adapts():
    _, gated = _run("rl2ac", z=1.0)
    _, ungated = _run("rl2ac_ungated", z=1.0)
    _, integ = _run("integral", z=1.0)
    assert np.all(np.asarray(gated.pipeline_state.qpos[:, 2]) > 0.8)  # still in the air after 0.1 s
    np.testing.assert_array_equal(np.asarray(gated.info["ctrl"].k_hat), 0.0)
    np.testing.assert_array_equal(np.asarray(integ.info["ctrl"].xi), 0.0)
    assert np.all(np.abs(np.asarray(ungated.info["ctrl"].k_hat)) > 0)


def test_integral_and_dob_compensate_a_standing_robot():
    """Standing robots: the integral has accumulated q_ref - q in stance, the DOB's estimate
    acts, each leg's compensation is all or nothing (stance is per leg), and the DOB's is -d_hat."""
    for name in ("integral", "dob"):
        _, s = _run(name)
        ctrl = s.info["ctrl"]
        comp = np.abs(np.asarray(ctrl.tau_comp)).reshape(-1, 4, 3)  # [robots, legs, joints]
        on = np.all(comp > 1e-4, axis=2)  # [robots, legs]
        assert np.all(on.sum(1) >= 2), (name, comp)  # at least two legs down, compensated
        np.testing.assert_array_equal(comp[~on], 0.0)  # the others not at all
        if name == "integral":
            xi = np.abs(np.asarray(ctrl.xi)).reshape(-1, 4, 3)
            assert np.all(xi[on] > 0)  # integrated while in stance
        else:
            gate = np.repeat(on, 3, axis=1).astype(np.float32)  # [robots, 12]
            np.testing.assert_allclose(np.asarray(ctrl.tau_comp), -gate * np.asarray(ctrl.d_hat), rtol=1e-6)


def test_the_now_laws_fix_their_reference_and_take_the_envs_policy_step():
    i_now, d_now = A1Env(law="integral_now", **QUIET), A1Env(law="dob_now", **QUIET)
    assert (i_now.ctrl_params.error, d_now.ctrl_params.reference) == ("q_ref_now", "now")
    plain = A1Env(law="integral", **QUIET).ctrl_params
    assert plain.error == "q_ref" and plain.swing_leak == 0.0  # the q_r integral is held in swing
    assert i_now.ctrl_params.swing_leak == laws.INTEGRAL_NOW_SWING_LEAK > 0  # integral_now's decays
    assert laws.get("integral_now").make_params(30.0, 0.75, swing_leak=5.0).swing_leak == 5.0  # a setting wins
    assert i_now.ctrl_params.policy_dt == d_now.ctrl_params.policy_dt == pytest.approx(i_now.dt)
    coarse = A1Env(law="integral_now", sim_dt=0.005, n_substeps=4, **QUIET)
    assert (coarse.ctrl_params.dt, coarse.ctrl_params.policy_dt) == (0.005, pytest.approx(0.02))
    with pytest.raises(ValueError, match=r"^ctrl_params.policy_dt=0.01 differs from the env's policy step"):
        A1Env(law="integral_now", ctrl_params=integral.Params(kp=30.0, policy_dt=0.01, error="q_ref_now"))


def test_bad_law_choices_are_one_line_errors():
    with pytest.raises(ValueError, match=r"EnvConfig.law='pid': must be one of \('pd', 'rl2ac'"):
        A1Env(law="pid")
    with pytest.raises(ValueError, match=r"^ctrl_params is a rl2ac_jax.controller.Params; law='dob' takes rl2ac_jax.dob.Params$"):
        A1Env(law="dob", ctrl_params=C.Params())
    with pytest.raises(ValueError, match="unknown law 'x'"):
        laws.get("x")
