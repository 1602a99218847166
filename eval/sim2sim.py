"""`python -m eval.sim2sim`: the A1 in native MuJoCo (C, mj_step at 1 ms), run by the numpy runtime.

    python -m eval.sim2sim --checkpoint untrained --seconds 2
    python -m eval.sim2sim --checkpoint policy.npz --disturbance heavy_load --out sim2sim.json
    python -m eval.sim2sim --checkpoint checkpoints/rl2ac_a1 --viewer

A sim-to-sim check of the MJX results, as done before hardware: a second simulator (MuJoCo C,
float64, the same MJCF from envs.a1.model.load_mj_model), driven the way the robot's computer
would drive it (rl2ac_jax/numpy_runtime.py, no JAX in the loop). The loop is the env's
(envs/a1/env.py `step_with_model` / `substeps`), written against MuJoCo's C API:

    every 20 ms   o_t (env `_policy_obs`, legged_gym noise) -> history -> policy (numpy)
                  a = q_default + 0.25 clip(action, +-10),  q_ref = q_r + q_default
    every 1 ms    stance = foot contacts (dist < 1 mm) x adapt -> RL2AC (numpy) -> actuator model
                  (envs/a1/actuator.py: strength, clip 33.5 Nm, friction, damping) -> mj_step

Disturbances are envs/a1/disturbance.py's, applied as the env applies them: the payload's mass,
CoM and inertia written into the trunk by envs.a1.model.add_payload (then mj_setConst, which
MJX skips: MuJoCo issue 1607, measured negligible in tests/test_a1_model.py), the external joint
torque in qfrc_applied, the push in xfrc_applied on the trunk, friction / damping / motor
strength in the actuator model. Modes are the sweeps': "original" (no disturbance, PD),
"baseline" (disturbance, PD: RL2AC with adapt = 0 is exactly PD), "proposed" (disturbance,
RL2AC). Each robot starts as the env starts one (home pose, joint noise 0.1 rad, random heading,
Table II Kp / Kd / motor-strength factors; numpy's RNG, so not the MJX robots' draws; `--start
mjx` takes the start from the MJX env's reset instead). Metrics are the sweeps' (eval.sweeps
summary rows: mean_vx, fall_rate, tracking_error, gait_frequency, ...), plus "vx" and "fall".

Differences from the MJX env, by construction: flat ground only; contacts in MuJoCo C exist
only within the geoms' margin, so foot contact is read as the env reads it, from the signed
foot-floor distance (mj_geomDistance, < 1 mm), not from d.contact; in the first substep after a
reset the env reads contacts left over from its template data, here they are the start pose's.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from typing import Optional, Sequence

import mujoco
import numpy as np
import tyro

from envs.a1 import actuator as actuator_lib
from envs.a1 import constants as c
from envs.a1 import disturbance as D
from envs.a1 import env as env_lib
from envs.a1 import model as a1_model
from envs.a1 import randomize
from rl2ac_jax import numpy_runtime as rt
from rl2ac_jax.controller import PAPER_SETTINGS

# name -> (disturbance factory, PAPER_SETTINGS key): the sweeps' conditions (eval/experiments.py).
DISTURBANCES = {
    "none": (D.none, "heavy_load"),
    "heavy_load": (lambda: D.payload(19.0), "heavy_load"),  # Fig. 6-8
    "leg_torque": (lambda: D.leg_torque("FR"), "leg_torque"),  # Fig. 11-14
    "lateral_torque": (lambda: D.payload(3.0, (0.0, -0.3, 0.0)), "lateral_torque"),  # Fig. 15-18
    "sim_to_real": (D.sim_to_real, "slow_motion"),  # Fig. 19-21
}
MODES = ("original", "baseline", "proposed")


def numpy_disturbance(dist: D.Disturbance) -> dict[str, np.ndarray]:
    """A Disturbance pytree as a dict of float64 numpy arrays."""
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
    q = c.Q_DEFAULT + rng.uniform(-1.0, 1.0, 12) * cfg.init_joint_noise
    yaw = rng.uniform(-np.pi, np.pi)
    qpos = np.array(mj_model.key(c.HOME_KEYFRAME).qpos, np.float64)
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
        if cfg.terrain != "flat":
            raise ValueError(f"sim2sim runs on flat ground only (EnvConfig.terrain={cfg.terrain!r})")
        self.cfg, self.dist = cfg, dist
        m = a1_model.load_mj_model()
        self.ids = a1_model.model_ids(m)
        if not cfg.knee_collision:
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
                                       np.float64) * np.asarray(c.TRUNK_HALF_EXTENTS)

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
        rules = {"height": qpos[2] < cfg.fall_height,
                 "tilt": rt.projected_gravity(qpos[3:7])[2] > -np.cos(cfg.tilt_limit)}
        if cfg.trunk_contact:
            rot = d.xmat[ids.trunk_body].reshape(3, 3)
            corners = d.xpos[ids.trunk_body] + self._local_corners @ rot.T
            rules["trunk_contact"] = corners[:, 2].min() < cfg.trunk_contact_height
        if cfg.knee_height > 0:
            rules["knee"] = d.xpos[ids.calf_bodies][:, 2].min() < cfg.knee_height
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
    settings: kappa, lambda0, k0 (default the heavy-load ones); obs_noise: the env's noise level
    (default EnvConfig.obs_noise); seed: the observation noise's (an int or a tuple).
    """

    def __init__(self, policy: rt.Policy, dist: dict, start: Start, adapt: float = 1.0,
                 settings: Optional[dict] = None, variant: str = "diagonal", obs_noise: Optional[float] = None,
                 seed=0, cfg: env_lib.EnvConfig = env_lib.EnvConfig()):
        self.policy, self.dist, self.cfg, self.adapt = policy, dist, cfg, float(adapt)
        self.sim = NativeA1(dist, cfg)
        self.sim.reset(start)
        env = policy.meta["env"]
        settings = dict(PAPER_SETTINGS["heavy_load"] if settings is None else settings)
        # as the env's substeps: the controller's Kp, Kd carry this robot's Table II factors
        params = rt.controller_params(policy.meta, kp=cfg.kp * start.kp_factor, kd=cfg.kd * start.kd_factor,
                                      tau_limit=c.TORQUE_LIMIT, variant=variant, **settings)
        self.ctrl = rt.RL2AC(params, 12)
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
        for _ in range(self.cfg.n_substeps):
            q, qd = d.qpos[7:19].copy(), d.qvel[6:18].copy()
            t0 = time.perf_counter()
            stance = np.repeat(sim.foot_contact(), 3) * self.adapt
            tau = self.ctrl.step(a, q_ref, q, qd, self.tau_meas, stance)
            self.t_ctrl += time.perf_counter() - t0
            tau = deliver(tau, qd, self.strength, self.dist["joint_friction"], self.dist["joint_damping"],
                          c.TORQUE_LIMIT)
            d.ctrl[:] = tau
            mujoco.mj_step(m, d)
            self.tau_meas = tau + self.external
        obs = sim.policy_obs(self.policy, self.command, raw)
        self.history.push(obs + self.noise * self.rng.uniform(-1.0, 1.0, self.noise.shape))
        self.alive *= 0.0 if any(sim.fall_rules().values()) else 1.0
        self.steps += 1
        k_hat, qpos = self.ctrl.state.k_hat, d.qpos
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
    dt = c.SIM_DT * loop.cfg.n_substeps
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
              "controller_us": 1e6 * loop.t_ctrl / (n * loop.cfg.n_substeps)}
    return {k: np.asarray(v, np.float64) for k, v in rec.items()}, timing


def run(policy: rt.Policy, disturbance: str = "none", modes: Optional[Sequence[str]] = None, seconds: float = 10.0,
        num_robots: int = 1, seed: int = 0, command=(0.5, 0.0, 0.0), settings: Optional[dict] = None,
        variant: str = "diagonal", obs_noise: Optional[float] = None, push_force=None, start: str = "native",
        viewer=None, label: str = "") -> dict:
    """Every mode x robot for one disturbance; returns {"rows": sweep summary rows, "settings": ...}."""
    from eval import sweeps
    from eval.rollout import Record

    if disturbance not in DISTURBANCES:
        raise ValueError(f"unknown disturbance {disturbance!r}; choose from {', '.join(DISTURBANCES)}")
    make, settings_key = DISTURBANCES[disturbance]
    dist = make()
    if push_force is not None:
        dist = dist.replace(push_force=np.asarray(push_force, np.float32))
    settings = dict(PAPER_SETTINGS[settings_key] if settings is None else settings)
    modes = tuple(modes or (("original",) if disturbance == "none" and push_force is None else ("baseline", "proposed")))
    bad = [mo for mo in modes if mo not in MODES]
    if bad:
        raise ValueError(f"unknown mode {bad[0]!r}; choose from {', '.join(MODES)}")
    cfg = env_lib.EnvConfig(controller="rl2ac", variant=variant, auto_reset=False)
    starts = _starts(start, num_robots, seed, command, cfg)
    cond = sweeps.Condition(disturbance, dist, command=tuple(float(x) for x in command), settings=settings, modes=modes)
    warmup = min(1.0, seconds / 4)
    rows, timings = [], []
    for mode in modes:
        d = numpy_disturbance(D.none() if mode == "original" else dist)
        recs = []
        for r, st in enumerate(starts):
            rec, timing = simulate(policy, d, st, seconds, viewer, adapt=1.0 if mode == "proposed" else 0.0,
                                   settings=settings, variant=variant, obs_noise=obs_noise, seed=(seed, r, 1), cfg=cfg)
            recs.append(rec)
            timings.append(timing)
        T = min(len(x["alive"]) for x in recs)
        stacked = Record(**{k: np.stack([x[k][:T] for x in recs], axis=1) for k in recs[0]})  # [T, R, ...]
        # the sweeps' own metric code on a one-group batch (eval/sweeps.py _group, summary_row)
        group = sweeps._group(0, cond, mode, [(0,)] * len(starts), stacked, c.SIM_DT * cfg.n_substeps, warmup)
        row = sweeps.summary_row(group)
        row.update(vx=row["mean_vx"], fall=row["fall_rate"], simulator="mujoco-c")
        rows.append(row)
    mean = lambda k: float(np.mean([t[k] for t in timings]))  # noqa: E731
    return {"experiment": "sim2sim", "rows": rows, "settings": {
        "simulator": f"MuJoCo C {mujoco.__version__}, mj_step at {c.SIM_DT * 1e3:g} ms, flat ground",
        "policy": label, "disturbance": disturbance, "push_force": None if push_force is None else list(push_force),
        "seconds": seconds, "num_robots": num_robots, "seed": seed, "variant": variant, "start": start,
        "obs_noise": cfg.obs_noise if obs_noise is None else obs_noise, "randomize_actuator": cfg.randomize_actuator,
        "wall_s": round(sum(t["wall_s"] for t in timings), 3), "real_time_factor": mean("real_time_factor"),
        "policy_step_us": mean("policy_us"), "controller_step_us": mean("controller_us")}}


def _starts(kind: str, num_robots: int, seed: int, command, cfg) -> list[Start]:
    if kind == "native":
        mj = a1_model.load_mj_model()
        return [sample_start(np.random.default_rng([seed, r, 0]), command, cfg, mj) for r in range(num_robots)]
    if kind == "mjx":  # the MJX env's own reset (one robot per key fold_in(PRNGKey(seed), r))
        import jax

        env = env_lib.A1Env(cfg)
        reset = jax.jit(lambda k: env.reset_with(k, command=np.asarray(command, np.float32)))
        return [start_from_env(reset(jax.random.fold_in(jax.random.PRNGKey(seed), r))) for r in range(num_robots)]
    raise ValueError(f"--start must be 'native' or 'mjx' (got {kind!r})")


def load_runtime(checkpoint: Optional[str]) -> tuple[rt.Policy, str]:
    """(numpy policy, label) from an exported .npz, a checkpoint folder, 'untrained' or None (shipped)."""
    if checkpoint is not None and checkpoint.endswith(".npz"):
        p = rt.load(checkpoint)
        return p, f"{checkpoint} ({p.meta.get('source', '')})"
    from eval import export, policies

    policy, label = policies.resolve(checkpoint)
    return rt.Policy.from_arrays(export.policy_arrays(policy, label), label), label


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: Optional[str] = None
    """An exported .npz, a checkpoint folder, or 'untrained' (random weights); default the shipped one."""
    disturbance: str = "none"
    """none, heavy_load (19 kg), leg_torque (RF leg), lateral_torque (3 kg, 0.3 m right), sim_to_real."""
    modes: Optional[str] = None
    """Comma-separated of original, baseline, proposed; default original (none) or baseline,proposed."""
    seconds: float = 10.0
    num_robots: int = 1
    """Robots per mode, run one after the other (starts drawn per robot from --seed)."""
    seed: int = 0
    command: tuple[float, float, float] = (0.5, 0.0, 0.0)
    variant: str = "diagonal"
    kappa: Optional[float] = None
    lambda0: Optional[float] = None
    k0: Optional[float] = None
    """RL2AC settings; default the paper's for the disturbance (controller.PAPER_SETTINGS)."""
    obs_noise: Optional[float] = None
    """Observation noise level; default the env's (1.0, legged_gym)."""
    push_force: Optional[tuple[float, float, float]] = None
    """A constant world-frame force on the trunk (N), added to the disturbance."""
    start: str = "native"
    """native (numpy draws, the env's distributions) or mjx (the MJX env's reset, needs jax)."""
    viewer: bool = False
    """Watch in mujoco.viewer (needs a display)."""
    out: Optional[str] = None
    """Write the metrics JSON here."""


def _error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


class PassiveViewer:
    """mujoco.viewer's passive window, re-opened on each run's model and data."""

    def __init__(self):
        self.handle = None

    def attach(self, sim: NativeA1) -> None:
        import mujoco.viewer

        if self.handle is not None:
            self.handle.close()
        self.handle = mujoco.viewer.launch_passive(sim.model, sim.data)

    def is_running(self) -> bool:
        return self.handle is not None and self.handle.is_running()

    def sync(self) -> None:
        self.handle.sync()


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform == "darwin"


def main(argv=None) -> int:
    args = tyro.cli(Args, args=argv)
    if not args.seconds > 0:
        return _error(f"--seconds must be > 0 (got {args.seconds})")
    if args.num_robots < 1:
        return _error(f"--num-robots must be >= 1 (got {args.num_robots})")
    if args.variant not in rt.VARIANTS:
        return _error(f"--variant must be one of {rt.VARIANTS} (got {args.variant!r})")
    if args.viewer and not has_display():
        return _error("--viewer needs a display (DISPLAY / WAYLAND_DISPLAY is not set); run without --viewer")
    from rl2ac_jax.checkpoint_io import CheckpointError

    try:
        policy, label = load_runtime(args.checkpoint)
    except (CheckpointError, FileNotFoundError, ValueError) as e:
        return _error(f"{str(e).splitlines()[0] if str(e) else type(e).__name__} "
                      "(pass --checkpoint PATH or policy.npz, or --checkpoint untrained)")
    _, key = DISTURBANCES.get(args.disturbance, (None, "heavy_load"))
    settings = dict(PAPER_SETTINGS[key])
    settings.update({k: v for k, v in (("kappa", args.kappa), ("lambda0", args.lambda0), ("k0", args.k0)) if v is not None})
    modes = None if args.modes is None else [x.strip() for x in args.modes.split(",")]
    viewer = PassiveViewer() if args.viewer else None
    try:
        payload = run(policy, args.disturbance, modes, args.seconds, args.num_robots, args.seed, args.command,
                      settings, args.variant, args.obs_noise, args.push_force, args.start, viewer, label)
    except ValueError as e:
        return _error(str(e).splitlines()[0])
    from eval import experiments, io

    print("\n".join(experiments.table(payload["rows"])))
    s = payload["settings"]
    print(f"MuJoCo C, {s['seconds']:g} s x {s['num_robots']} robot(s) per mode: wall {s['wall_s']:.2f} s "
          f"(x{s['real_time_factor']:.1f} real time); policy step {s['policy_step_us']:.0f} us, "
          f"controller step {s['controller_step_us']:.1f} us (numpy runtime, in the loop)")
    if args.out:
        io.write_json(args.out, payload)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
