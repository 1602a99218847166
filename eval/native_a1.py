"""One A1 in native MuJoCo (C, mj_step at 1 ms) run by the numpy runtime: the env's loop in C's API.

The loop is the env's (envs/a1/env.py `step_with_model` / `substeps`), driven the way the robot's
computer would drive it (rl2ac_jax/numpy_runtime.py, no JAX in the loop):

    every 20 ms   o_t (env `_policy_obs`, legged_gym noise) -> history -> policy (numpy)
                  a = q_default + 0.25 clip(action, +-10),  q_ref = q_r + q_default
    every 1 ms    stance = foot contacts (dist < 1 mm) x adapt -> RL2AC (numpy, Eq. 9-15) ->
                  actuator model (envs/a1/actuator.py: strength, clip 33.5 Nm, friction,
                  damping) -> mj_step

Disturbances are envs/a1/disturbance.py's, applied as the env applies them: the payload's mass,
CoM and inertia written into the trunk by envs.a1.model.add_payload (then mj_setConst, which
MJX skips: MuJoCo issue 1607), the external joint torque in qfrc_applied, the push in
xfrc_applied on the trunk, friction / damping / motor strength in the actuator model. A robot
starts as the env starts one (`sample_start`: home pose, joint noise, random heading, Table II
factors, numpy's RNG) or from an MJX env state (`start_from_env`). eval/sim2sim.py runs the
experiment on top of this.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Optional

import mujoco
import numpy as np

from envs.a1 import actuator as actuator_lib
from envs.a1 import constants
from envs.a1 import disturbance as disturbance_lib
from envs.a1 import env as env_lib
from envs.a1 import model as a1_model
from envs.a1 import randomize
from rl2ac_jax import laws as laws_lib
from rl2ac_jax import numpy_runtime as rt
from rl2ac_jax.controller import PAPER_SETTINGS

# The 1 kHz laws the numpy runtime has (rl2ac_jax/laws.py names): RL2AC, integral_now, the DOB.
LAWS = ("rl2ac", "integral_now", "dob", "dob_now")


def law_fields(law: str) -> tuple[str, ...]:
    """The settings `make_law` takes for `law`: its numpy Params fields, less the gains, dt, torque
    limit and policy step (the robot's and the env's) and what the law's name fixes."""
    cls = {"rl2ac": rt.ControllerParams, "integral_now": rt.IntegralParams}.get(law, rt.DOBParams)
    fixed = {"kp", "kd", "tau_limit", "dt", "policy_dt", "error", "reference"}
    return tuple(sorted(f.name for f in dataclasses.fields(cls) if f.name not in fixed))


def make_law(law: str, meta: dict, kp, kd, cfg: env_lib.EnvConfig, settings: dict, variant: str = "diagonal"):
    """The numpy runtime's loop object for `law`, with this robot's gains and the env's defaults
    (envs/a1/env.py `_law_defaults`, rl2ac_jax/laws.py); settings override them."""
    common = dict(kp=kp, kd=kd, tau_limit=constants.TORQUE_LIMIT, dt=cfg.sim.dt)
    policy_dt = cfg.sim.dt * cfg.sim.n_substeps
    unknown = sorted(set(settings) - set(law_fields(law))) if law in LAWS else []
    if unknown:
        raise ValueError(f"unknown setting {unknown[0]!r} for law {law!r}; choose from {', '.join(law_fields(law))}")
    if law == "rl2ac":
        return rt.RL2AC(rt.controller_params(meta, variant=variant, **common, **settings), 12)
    if law == "integral_now":
        base = dict(ki=constants.INTEGRAL_KI, tau_i_max=constants.INTEGRAL_TAU_MAX, swing_leak=laws_lib.INTEGRAL_NOW_SWING_LEAK)
        params = rt.IntegralParams(**common, policy_dt=policy_dt, error="q_ref_now", **{**base, **settings})
        return rt.Integral(params, 12)
    if law in ("dob", "dob_now"):
        base = dict(cutoff=constants.DOB_CUTOFF, d_max=constants.DOB_D_MAX)
        reference = "now" if law == "dob_now" else "q_ref"
        params = rt.dob_params(meta, **common, policy_dt=policy_dt, reference=reference, **{**base, **settings})
        return rt.DOB(params, 12)
    raise ValueError(f"unknown law {law!r}; the numpy runtime has {', '.join(LAWS)}")


def numpy_disturbance(dist: disturbance_lib.Disturbance) -> dict[str, np.ndarray]:
    """A Disturbance pytree as a dict of float64 numpy arrays (from the reset on: no onset here)."""
    if np.any(np.asarray(dist.onset) != 0.0):
        raise ValueError(f"onset={np.asarray(dist.onset).tolist()}: the MuJoCo C runtime applies disturbances "
                         "from the reset only; use onset=0 (or the MJX sweeps, which honour it)")
    return {f.name: np.asarray(getattr(dist, f.name), np.float64) for f in dataclasses.fields(dist)}


def deliver(tau_cmd, qd, strength, friction, damping, limit):
    """envs/a1/actuator.py `deliver` in numpy: strength clip(tau, +-limit) - friction tanh(qd / v_s) - damping qd."""
    tau = strength * np.clip(tau_cmd, -limit, limit)
    return tau - friction * np.tanh(qd / actuator_lib.V_STRIBECK) - damping * qd


def obs_noise_scale() -> np.ndarray:
    """The env's per-entry uniform noise amplitude [45] (A1Env._noise; legged_gym's noise scales)."""
    e = env_lib
    return np.concatenate([
        np.full(3, e.NOISE_ANG_VEL * e.OBS_SCALE_ANG_VEL), np.full(3, e.NOISE_GRAVITY), np.zeros(3),
        np.full(12, e.NOISE_DOF_POS), np.full(12, e.NOISE_DOF_VEL * e.OBS_SCALE_DOF_VEL), np.zeros(12),
    ])


@dataclasses.dataclass
class Start:
    """One robot's episode start: pose, twist, command and Table II actuator factors."""

    qpos: np.ndarray  # [19]
    qvel: np.ndarray  # [18]
    command: np.ndarray  # [3] (vx, vy, yaw rate), fixed over the run
    kp_factor: float = 1.0
    kd_factor: float = 1.0
    motor_strength: np.ndarray = dataclasses.field(default_factory=lambda: np.ones(12))


def sample_start(rng: np.random.Generator, command, cfg: env_lib.EnvConfig, mj_model) -> Start:
    """As the env's `_new_episode` draws one (its distributions; numpy's RNG)."""
    q = constants.Q_DEFAULT + rng.uniform(-1.0, 1.0, 12) * cfg.init_joint_noise
    yaw = rng.uniform(-np.pi, np.pi)
    qpos = np.array(mj_model.key(constants.HOME_KEYFRAME).qpos, np.float64)
    qpos[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    qpos[7:19] = q
    qvel = np.zeros(mj_model.nv)
    base_vel = getattr(cfg, "init_base_vel", 0.0)
    if base_vel > 0:
        qvel[0:6] = rng.uniform(-1.0, 1.0, 6) * base_vel
    start = Start(qpos, qvel, np.asarray(command, np.float64))
    if cfg.randomize_actuator:
        start.kp_factor = float(rng.uniform(*randomize.KP_FACTOR_RANGE))
        start.kd_factor = float(rng.uniform(*randomize.KD_FACTOR_RANGE))
        start.motor_strength = rng.uniform(*randomize.MOTOR_STRENGTH_RANGE, 12)
    return start


def start_from_env(state) -> Start:
    """The Start of one MJX env robot (a brax State from A1Env.reset*, unbatched)."""
    d, act = state.pipeline_state, state.info["actuator"]
    return Start(
        qpos=np.asarray(d.qpos, np.float64), qvel=np.asarray(d.qvel, np.float64),
        command=np.asarray(state.info["command"], np.float64), kp_factor=float(act.kp_factor),
        kd_factor=float(act.kd_factor), motor_strength=np.asarray(act.motor_strength, np.float64))


class NativeA1:
    """The A1 in MuJoCo C with one disturbance applied as the env applies it (flat ground)."""

    def __init__(self, dist: dict, cfg: env_lib.EnvConfig = env_lib.EnvConfig()):
        if cfg.terrain.kind != "flat":
            raise ValueError(f"sim2sim runs on flat ground only (EnvConfig.terrain.kind={cfg.terrain.kind!r})")
        self.cfg, self.dist = cfg, dist
        m = a1_model.load_mj_model()
        self.ids = a1_model.model_ids(m)
        m.opt.iterations, m.opt.ls_iterations = cfg.sim.solver_iterations, cfg.sim.ls_iterations  # as the env
        m.opt.impratio, m.opt.timestep = cfg.sim.impratio, cfg.sim.dt
        if not cfg.sim.knee_collision:
            m.geom_contype[self.ids.knee_geoms] = 0
            m.geom_conaffinity[self.ids.knee_geoms] = 0
        if dist["payload_mass"] != 0.0 or np.any(dist["payload_offset"] != 0.0):
            loaded = a1_model.add_payload(a1_model.load_mjx_model(m), float(dist["payload_mass"]),
                                          np.asarray(dist["payload_offset"], np.float32))
            for f in a1_model.PAYLOAD_FIELDS:
                getattr(m, f)[:] = np.asarray(getattr(loaded, f), np.float64)
            mujoco.mj_setConst(m, mujoco.MjData(m))  # derived constants, which MJX leaves stale
        self.model, self.data = m, mujoco.MjData(m)
        self._local_corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                                       np.float64) * np.asarray(constants.TRUNK_HALF_EXTENTS)

    def reset(self, start: Start) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = start.qpos, start.qvel
        d.qfrc_applied[6:18] = self.dist["joint_torque"]
        d.xfrc_applied[self.ids.trunk_body, :3] = self.dist["push_force"]
        mujoco.mj_forward(m, d)

    def foot_contact(self) -> np.ndarray:
        """[4] 0/1: foot-floor signed distance below 1 mm (envs.a1.model.foot_contact's rule).

        After mj_step the geometry is that of the step's start, as MJX's contacts are."""
        m, d, ids = self.model, self.data, self.ids
        return np.array([float(mujoco.mj_geomDistance(m, d, int(g), ids.floor_geom, 0.01, None)
                               < a1_model.CONTACT_DIST_THRESHOLD) for g in ids.foot_geoms])

    def fall_rules(self) -> dict[str, bool]:
        """The env's termination rules on flat ground (A1Env.termination)."""
        cfg, d, ids = self.cfg, self.data, self.ids
        qpos = d.qpos
        rules = {"height": qpos[2] < cfg.termination.fall_height} if cfg.termination.fall_height > 0 else {}
        rules["tilt"] = rt.projected_gravity(qpos[3:7])[2] > -np.cos(cfg.termination.tilt_limit)
        if cfg.termination.trunk_contact:
            rot = d.xmat[ids.trunk_body].reshape(3, 3)
            corners = d.xpos[ids.trunk_body] + self._local_corners @ rot.T
            rules["trunk_contact"] = corners[:, 2].min() < cfg.termination.trunk_contact_height
        if cfg.termination.knee_height > 0:
            rules["knee"] = d.xpos[ids.calf_bodies][:, 2].min() < cfg.termination.knee_height
        rules["nonfinite"] = not np.all(np.isfinite(qpos))
        return {k: bool(v) for k, v in rules.items()}

    def policy_obs(self, policy: rt.Policy, command, last_action) -> np.ndarray:
        """o_t [45] of this state, without noise (A1Env._policy_obs)."""
        d = self.data
        return rt.observation(policy.meta, policy.q_default, d.qvel[3:6], rt.projected_gravity(d.qpos[3:7]),
                              command, d.qpos[7:19], d.qvel[6:18], last_action)

    def v_body(self) -> np.ndarray:
        return rt.quat_rotate_inv(self.data.qpos[3:7], self.data.qvel[0:3])


RECORD_FIELDS = ("v_body", "w_z", "pos", "yaw", "gravity", "com_xy", "q", "q_ref", "a", "k_hat", "tau_comp",
                 "contact", "alive")  # eval.rollout.Record's


class Loop:
    """The robot's computer and the simulator for one robot: `step()` is one 50 Hz policy step.

    policy: the numpy runtime's; dist: numpy_disturbance(...); adapt 0: PD (Baseline / Original);
    law: one of LAWS; settings: its settings (RL2AC: kappa, lambda0, k0, default the heavy-load
    ones; the others: their Params fields, default the env's); obs_noise: the env's noise level
    (default EnvConfig.obs_noise); seed: the observation noise's (an int or a tuple).
    """

    def __init__(self, policy: rt.Policy, dist: dict, start: Start, adapt: float = 1.0,
                 settings: Optional[dict] = None, variant: str = "diagonal", obs_noise: Optional[float] = None,
                 seed=0, cfg: env_lib.EnvConfig = env_lib.EnvConfig(), law: str = "rl2ac"):
        self.policy, self.dist, self.cfg, self.adapt = policy, dist, cfg, float(adapt)
        self.sim = NativeA1(dist, cfg)
        self.sim.reset(start)
        env = policy.meta["env"]
        if settings is None:
            settings = PAPER_SETTINGS["heavy_load"] if law == "rl2ac" else {}
        # as the env's substeps: the law's Kp, Kd carry this robot's Table II factors
        self.ctrl = make_law(law, policy.meta, cfg.kp * start.kp_factor, cfg.kd * start.kd_factor, cfg, dict(settings),
                             variant)
        self.strength = start.motor_strength * dist["motor_strength"]
        self.external = dist["joint_torque"] if cfg.measured_torque_includes_external else 0.0
        self.noise = (cfg.obs_noise if obs_noise is None else obs_noise) * obs_noise_scale()
        self.rng = np.random.default_rng(seed)
        self.command = np.asarray(start.command, np.float64)
        self.history = rt.History(self.sim.policy_obs(policy, self.command, np.zeros(12)), env["history"])
        self.q_default = policy.q_default.astype(np.float64)
        self.tau_meas, self.alive = np.zeros(12), 1.0
        self.t_policy = self.t_ctrl = 0.0
        self.steps = 0

    def act(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The policy on the current history: (raw clipped action, joint targets a, q_ref), all [12]."""
        t0 = time.perf_counter()
        out = self.policy.act(self.history.newest, self.history.flat, velocity=self.sim.v_body())
        self.t_policy += time.perf_counter() - t0
        env = self.policy.meta["env"]
        raw = np.clip(out.action.astype(np.float64), -env["action_clip"], env["action_clip"])
        return raw, self.q_default + env["action_scale"] * raw, out.q_ref.astype(np.float64)

    def step(self, raw=None, a=None, q_ref=None) -> dict:
        """One policy step (the policy's own action unless raw, a, q_ref are given); its record."""
        if raw is None:
            raw, a, q_ref = self.act()
        sim, m, d = self.sim, self.sim.model, self.sim.data
        for _ in range(self.cfg.sim.n_substeps):
            q, qd = d.qpos[7:19].copy(), d.qvel[6:18].copy()
            t0 = time.perf_counter()
            stance = np.repeat(sim.foot_contact(), 3) * self.adapt
            tau = self.ctrl.step(a, q_ref, q, qd, self.tau_meas, stance)
            self.t_ctrl += time.perf_counter() - t0
            tau = deliver(tau, qd, self.strength, self.dist["joint_friction"], self.dist["joint_damping"],
                          constants.TORQUE_LIMIT)
            d.ctrl[:] = tau
            mujoco.mj_step(m, d)
            self.tau_meas = tau + self.external
        obs = sim.policy_obs(self.policy, self.command, raw)
        self.history.push(obs + self.noise * self.rng.uniform(-1.0, 1.0, self.noise.shape))
        self.alive *= 0.0 if any(sim.fall_rules().values()) else 1.0
        self.steps += 1
        k_hat, qpos = getattr(self.ctrl.state, "k_hat", np.zeros(12)), d.qpos  # K_hat: RL2AC only
        return {
            "v_body": sim.v_body(),
            "w_z": d.qvel[5],
            "pos": qpos[:3].copy(),
            "yaw": np.arctan2(2 * (qpos[3] * qpos[6] + qpos[4] * qpos[5]), 1 - 2 * (qpos[5] ** 2 + qpos[6] ** 2)),
            "gravity": rt.projected_gravity(qpos[3:7]),
            "com_xy": d.subtree_com[sim.ids.trunk_body, :2].copy(),
            "q": qpos[7:19].copy(),
            "q_ref": q_ref,
            "a": a,
            "k_hat": k_hat.copy() if k_hat.ndim == 1 else np.diagonal(k_hat).copy(),
            "tau_comp": self.ctrl.state.tau_comp.copy(),
            "contact": sim.foot_contact(),
            "alive": self.alive,
        }


def simulate(policy: rt.Policy, dist: dict, start: Start, seconds: float, viewer=None, **loop_args
             ) -> tuple[dict, dict]:
    """One robot for `seconds`: (records {name: [T, ...]} of eval.rollout.Record's fields, timing).

    loop_args: Loop's. The simulation goes on after a fall, as in the sweeps (alive marks it).
    """
    loop = Loop(policy, dist, start, **loop_args)
    dt = loop.cfg.sim.dt * loop.cfg.sim.n_substeps
    if viewer is not None:
        viewer.attach(loop.sim)
    rec = {k: [] for k in RECORD_FIELDS}
    wall0 = time.perf_counter()
    for _ in range(int(round(seconds / dt))):
        step_start = time.perf_counter()
        for k, v in loop.step().items():
            rec[k].append(v)
        if viewer is not None:
            if not viewer.is_running():
                break
            viewer.sync()
            time.sleep(max(0.0, dt - (time.perf_counter() - step_start)))
    wall = time.perf_counter() - wall0
    n = max(loop.steps, 1)
    timing = {"wall_s": wall, "real_time_factor": n * dt / max(wall, 1e-9), "policy_us": 1e6 * loop.t_policy / n,
              "controller_us": 1e6 * loop.t_ctrl / (n * loop.cfg.sim.n_substeps)}
    return {k: np.asarray(v, np.float64) for k, v in rec.items()}, timing
