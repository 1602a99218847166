"""The A1 locomotion env on MJX: one policy step = the policy acts once, then 20 substeps at 1 kHz.

    policy action (50 Hz) ─► a = q_default + 0.25 clip(action) ─┐
                                                                 ▼   jax.lax.scan, 20 x 1 ms
                               law.step (rl2ac_jax/laws.py) ─► actuator ─► mjx.step

A brax `Env` for one robot (`jax.vmap` it, or use `VmapEnv`), registered as "rl2ac_a1":
`brax.envs.get_environment("rl2ac_a1", controller="rl2ac")`. `State.pipeline_state` is the
`mjx.Data` (so `pipeline_state.qpos[2]` is the trunk height).

Action layout (documented side input for q_ref):
- controller "pd": action [12]; joint targets a = q_default + 0.25 * clip(action, +-10).
- controller "rl2ac" (and every law that uses q_ref: "rl2ac_ungated", "integral", "dob"): action
  [24] = [policy action (12), q_r - q_default (12)], where q_r is the CENet's estimate of q_{t+1}
  (radians, relative to the default pose; rl2ac_jax.policy returns it).

Observations (Section V-A), `state.obs` is a dict:
- "state" [45]: o_t = [omega * 0.25, projected gravity, command * (2, 2, 0.25), q - q_default,
  qd * 0.05, a_{t-1}], with legged_gym's uniform noise (scales below) times EnvConfig.obs_noise;
- "history" [225]: o_t, o_{t-1}, ..., o_{t-4} flattened, newest first (H = 5, for the CENet);
- "privileged" [3 + 3 + 187]: true body-frame base velocity v_t, the disturbance force on the
  body d_t (N, world frame), the height scan h_t (terrain height at 17 x 11 points around the
  base relative to the ground under the base: zeros on flat ground; see `height_scan`);
- "velocity" [3]: v_t, the CENet's velocity target;
- "q" [12]: true q - q_default, the CENet's q_r target (use the NEXT observation's, masked where
  done: the env auto-resets, so after a done step the observation is the new episode's).

Episodes end on a fall (terminated, `termination`: the trunk touching the ground, as legged_gym
terminates on base contact; the trunk below EnvConfig.fall_height above the ground
(`base_height`); the trunk tilted past tilt_limit; optionally a knee below knee_height) or at
episode_length steps (truncated: `info["truncation"] = 1`, kept apart from a fall). A kneeling
robot trips none of these. The env resets itself on done, with a fresh command and fresh Table II
actuator factors, keeping the robot's disturbance and controller settings
(EnvConfig.auto_reset=False turns this off for evaluation). With auto_reset (training) the first
episode of each robot starts at a random step (legged_gym's init_at_random_ep_len), so resets
and command resamples do not all fall on the same steps.

Commands (EnvConfig.command_mode): "yaw_rate" samples (vx, vy, yaw rate) from the ranges;
"heading" (legged_gym's heading_command) samples a target heading in [-pi, pi) instead of the
yaw rate and sets the yaw-rate command every step to clip(0.5 wrap(heading - yaw)), so a robot
turns to a heading and then walks straight. "auto" (default) is heading with the terrain
curriculum and yaw_rate otherwise: under yaw-rate commands most robots walk circles of radius
|v_xy| / |yaw rate| and end nearer their spawn point than the curriculum's demotion distance
(|cmd_xy| episode_s / 2) however well they track, so the curriculum cannot rise. The policy sees
the yaw-rate command either way; fixed commands (evaluation) are kept as given.

Contacts: the feet and the knees (spheres) collide with the floor; the knees' contacts are
penalized (reward "collision"), not terminated on. Trunk contact is geometric (its box's corners,
`model.trunk_corners`): the episode ends on it, so it is never simulated.

Reward (`reward_terms`, envs/a1/rewards.py): Table I's twelve terms plus legged_gym's feet air
time, knee collision and joint-limit terms, weights in EnvConfig.reward (rewards.RewardConfig),
the total clipped at 0 (legged_gym's only_positive_rewards) unless reward.only_positive=False.

Terrain (envs/a1/terrain.py; EnvConfig.terrain): "flat" keeps MuJoCo's plane. Any other kind
builds one heightfield of legged_gym-style tiles (rows = difficulty levels, columns = types) for
the whole batch; each robot is on one tile, `info["tile"]` = (level, column) int32 [2], chosen at
reset (random, from [0, curriculum_init_level] with the curriculum, or passed as `tile=` to
`reset_with` / `VmapEnv.reset`; `A1Env.tile("stairs_up", -1)` names one) and kept across
auto-resets unless the curriculum moves it. The robot spawns at its tile's centre. A robot whose
base leaves its tile's square ends its episode as a truncation (done = 1, `info["truncation"] =
1`, `info["off_tile"] = 1`, not a fall) and is respawned at its tile's centre by the auto-reset
(with auto_reset=False it walks on and the flag counts it). With EnvConfig.curriculum the level
moves at each episode end by legged_gym's rule (`terrain.curriculum_level`). Metrics
"off_tile" and "terrain_level" (legged_gym logs the mean level) are 0 on flat ground.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Optional

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import Env, State
from mujoco import mjx

from envs.a1 import actuator
from envs.a1 import constants as c
from envs.a1 import disturbance as dist_lib
from envs.a1 import model as a1_model
from envs.a1 import randomize
from envs.a1 import rewards
from envs.a1.rewards import RewardConfig
from envs.a1 import terrain as terrain_lib
from rl2ac_jax import controller as ctrl_lib
from rl2ac_jax import dob as dob_lib
from rl2ac_jax import integral as integral_lib
from rl2ac_jax import laws

OBS_SIZE = 45
HISTORY = 5  # H, Section V-A / DreamWaQ
# legged_gym's observation scales and noise (noise in the unscaled unit, times the scale).
OBS_SCALE_ANG_VEL = 0.25
OBS_SCALE_DOF_VEL = 0.05
COMMAND_SCALE = (2.0, 2.0, 0.25)
NOISE_ANG_VEL = 0.2
NOISE_GRAVITY = 0.05
NOISE_DOF_POS = 0.01
NOISE_DOF_VEL = 1.5
# The critic's height scan: legged_gym's 17 x 11 = 187 points.
SCAN_X = np.linspace(-0.8, 0.8, 17)
SCAN_Y = np.linspace(-0.5, 0.5, 11)
NUM_SCAN = SCAN_X.size * SCAN_Y.size
PRIVILEGED_SIZE = 3 + 3 + NUM_SCAN


COMMAND_MODES = ("auto", "yaw_rate", "heading")
HEADING_GAIN = 0.5  # legged_gym: yaw-rate command = 0.5 wrap(heading - yaw), then clipped


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Env settings; defaults are legged_gym's A1 and the paper's."""

    controller: str = "pd"  # rl2ac_jax/laws.py: "pd" (Eq. 2, training), "rl2ac" (Eq. 9-15), "integral", "dob", ...
    kp: float = c.KP  # Nm/rad, PD stiffness (constants.py says why 30, not legged_gym's 20)
    kd: float = c.KD  # Nm s/rad; alpha = kp / kd = 40 as legged_gym's
    variant: str = "diagonal"  # rl2ac_jax.controller variant
    episode_length: int = 1000  # policy steps (20 s), legged_gym
    n_substeps: int = c.N_SUBSTEPS  # 1 kHz substeps per 50 Hz policy step
    # Physics (and 1 kHz law) step, s: the paper's 1 ms. legged_gym trains its A1 at 5 ms with 4
    # substeps (200 Hz PD): `--env-kwargs sim_dt 0.005 n_substeps 4 solver_iterations 5` trains a
    # PD policy that way, 4x the policy steps/s on the CPU (5 ms steps need 5 Newton iterations to
    # converge in a gait, benchmarks/RESULTS.md). The sweeps and RL2AC run at 1 ms.
    sim_dt: float = c.SIM_DT
    action_clip: float = 10.0
    # Command ranges, sampled per episode: legged_gym's +-1 on every axis. Narrower ranges (the
    # paper's experiments walk forward at 0.1-0.5 m/s) make standing still earn 57% of what perfect
    # tracking earns, against 28% here (studies/standing_reward.py): a trap for PPO.
    command_x: tuple[float, float] = (-1.0, 1.0)  # m/s
    command_y: tuple[float, float] = (-1.0, 1.0)  # m/s
    command_yaw: tuple[float, float] = (-1.0, 1.0)  # rad/s
    # On stairs tiles (the grid's "stairs*" columns) vx and vy come from these ranges instead; ()
    # means command_x / command_y. A blind policy trained on +-1 everywhere climbs backward
    # (0.106 m steps: 81% reach the top at -0.5 m/s, 6% at +0.5; benchmarks/RESULTS.md): a forward
    # range there, e.g. --env-kwargs stairs_command_x 0.3,1 stairs_command_y -0.3,0.3, asks the
    # climb the paper's stairs experiment needs.
    stairs_command_x: tuple = ()  # m/s
    stairs_command_y: tuple = ()  # m/s
    command_resample_steps: int = 500  # resample mid-episode every 10 s (legged_gym)
    command_mode: str = "auto"  # "yaw_rate" | "heading" (legged_gym) | "auto": heading with the curriculum
    randomize_actuator: bool = True  # Table II Kp / Kd / motor strength factors per episode
    obs_noise: float = 1.0  # legged_gym noise_level
    push_force_max: float = 0.0  # N, uniform per episode on x, y (d_t); 0: no pushes
    init_base_vel: float = 0.0  # m/s, rad/s: base twist uniform in +-this at reset (legged_gym 0.5)
    init_joint_noise: float = 0.1  # rad, uniform around the default pose at reset
    base_height_target: float = 0.30  # m, h^des of Table I (the A1 stands at about 0.30 m)
    foot_clearance_target: float = 0.08  # m, p^des_f,z of Table I
    fall_height: float = 0.12  # m, trunk origin above the ground; 0: no height rule (the sweeps')
    knee_height: float = 0.0  # m, knee joint above the ground; 0: no knee rule (legged_gym)
    tilt_limit: float = 1.0  # rad from upright
    knee_collision: bool = True  # the knee spheres collide with the floor (False: feet only)
    trunk_contact: bool = True  # a trunk-box corner within trunk_contact_height of the ground ends it
    trunk_contact_height: float = 0.005  # m
    random_initial_step: bool = True  # legged_gym init_at_random_ep_len (only with auto_reset)
    reward: RewardConfig = RewardConfig()  # weights and clipping (rewards.py)
    measured_torque_includes_external: bool = False  # see envs/a1/actuator.py
    auto_reset: bool = True
    # jax.checkpoint each 1 kHz substep: reverse-mode gradients through a rollout store one
    # mjx.Data per substep and recompute the step's internals (eval/tune.py); no effect forward.
    remat_substeps: bool = False
    # Contact solver: Newton, 3 iterations / 5 line-search steps (the XML's). With impratio 100, one
    # iteration is not converged in a gait: a scripted trot in MJX then walks at 0.07 m/s instead
    # of 0.19 and earns half its reward (in MuJoCo C it walks the wrong way round); 3 iterations
    # match 10 within 0.01 m/s (studies/solver_convergence.py).
    solver_iterations: int = 3
    ls_iterations: int = 5
    # Friction-cone impedance ratio (the XML's 100, as Menagerie's A1: PD-standing feet hold). With
    # 1 the solve converges in one iteration in a gait, but standing feet creep ~3 cm in 5 s.
    impratio: float = 100.0
    # Terrain (envs/a1/terrain.py): "flat" (plane) or a tile-grid kind of terrain.KINDS.
    terrain: str = "flat"  # "flat" | "rough" | "stairs" | "slope" | "mixed" | "mixed_stairs" | "fig22"
    terrain_levels: int = terrain_lib.LEVELS  # difficulty rows (legged_gym num_rows)
    terrain_tile_size: float = terrain_lib.TILE_SIZE  # m (legged_gym terrain_length)
    terrain_scale: float = terrain_lib.SCALE  # m per hfield cell
    terrain_seed: int = 0  # noise of the rough tiles
    curriculum: bool = False  # legged_gym terrain curriculum (needs a terrain other than flat)
    curriculum_init_level: int = 5  # first levels drawn from [0, this] (legged_gym max_init_terrain_level)

    def __post_init__(self):
        def bad(field, rule):
            raise ValueError(f"EnvConfig.{field}={getattr(self, field)!r}: {rule}")

        if self.controller not in laws.NAMES:
            bad("controller", f"must be one of {laws.NAMES}")
        if self.variant not in ctrl_lib.VARIANTS:
            bad("variant", f"must be one of {ctrl_lib.VARIANTS}")
        for f in ("episode_length", "n_substeps", "command_resample_steps", "solver_iterations", "ls_iterations"):
            if int(getattr(self, f)) <= 0:
                bad(f, "must be a positive integer")
        for f in ("action_clip", "tilt_limit", "kp", "kd", "impratio", "sim_dt"):
            if not getattr(self, f) > 0:
                bad(f, "must be > 0")
        for f in ("obs_noise", "push_force_max", "init_joint_noise", "init_base_vel", "knee_height", "trunk_contact_height",
                  "fall_height"):
            if getattr(self, f) < 0:
                bad(f, "must be >= 0")
        if self.command_mode not in COMMAND_MODES:
            bad("command_mode", f"must be one of {COMMAND_MODES}")
        for f in ("command_x", "command_y", "command_yaw", "stairs_command_x", "stairs_command_y"):
            rng = getattr(self, f)
            if f.startswith("stairs") and len(rng) == 0:
                continue
            if len(rng) != 2 or rng[0] > rng[1]:
                bad(f, "must be (low, high) with low <= high" + (" or () for the plain range" if f.startswith("stairs") else ""))
        if self.terrain != "flat" and self.terrain not in terrain_lib.KINDS:
            bad("terrain", f"must be 'flat' or one of {tuple(terrain_lib.KINDS)}")
        if (self.stairs_command_x or self.stairs_command_y) and not (
                self.terrain != "flat" and any(t.startswith("stairs") for t in terrain_lib.KINDS[self.terrain])):
            bad("stairs_command_x" if self.stairs_command_x else "stairs_command_y",
                "needs a terrain with stairs columns (e.g. terrain='mixed_stairs')")
        if int(self.terrain_levels) <= 0:
            bad("terrain_levels", "must be a positive integer")
        for f in ("terrain_tile_size", "terrain_scale"):
            if not getattr(self, f) > 0:
                bad(f, "must be > 0")
        cells = self.terrain_tile_size / self.terrain_scale
        if abs(cells - round(cells)) > 1e-6:
            bad("terrain_scale", f"must divide terrain_tile_size={self.terrain_tile_size}")
        if self.curriculum and self.terrain == "flat":
            bad("curriculum", "needs a terrain other than 'flat'")
        if self.curriculum_init_level < 0:
            bad("curriculum_init_level", "must be >= 0")


    @property
    def heading_command(self) -> bool:
        """Whether the yaw-rate command follows a sampled heading (see the module docstring)."""
        return self.command_mode == "heading" or (self.command_mode == "auto" and self.curriculum)


def default_config() -> EnvConfig:
    return EnvConfig()


def _apply_overrides(config: EnvConfig, overrides: dict) -> EnvConfig:
    """EnvConfig with field=value overrides; reward_<term>=w sets EnvConfig.reward's fields."""
    fields = {f.name for f in dataclasses.fields(EnvConfig)}
    reward_fields = {f.name for f in dataclasses.fields(RewardConfig)}
    top, reward = {}, {}
    for k, v in overrides.items():
        v = tuple(v) if isinstance(v, list) else v
        if k in fields and isinstance(getattr(config, k), tuple) and isinstance(v, str):
            try:  # a range from the command line: --env-kwargs command_x -1,1 (or "-1 1")
                v = tuple(float(x) for x in v.replace(",", " ").split())
            except ValueError:
                raise ValueError(f"rl2ac_a1: {k}={v!r} must be numbers like '-1,1'") from None
        if k.startswith("reward_") and k[len("reward_"):] in reward_fields:
            reward[k[len("reward_"):]] = v
        elif k in fields:
            top[k] = v
        else:
            raise ValueError(f"rl2ac_a1: unknown config field {k!r}; valid: {sorted(fields)} and "
                             f"reward_<{'|'.join(sorted(reward_fields))}>")
    if reward:
        top["reward"] = dataclasses.replace(top.get("reward", config.reward), **reward)
    return dataclasses.replace(config, **top)


@jax.jit
def _forward_at_qpos0(mjx_model: mjx.Model) -> mjx.Data:
    """mjx.forward of a fresh Data: the template every reset starts from. Module-level, so every
    A1Env of the same model layout (PD, RL2AC, integral, DOB on one terrain) reuses one compiled
    program, where each env jitting its own took 7-10 s on a 2-core CPU (benchmarks/sweep_setup.py)."""
    return mjx.forward(mjx_model, mjx.make_data(mjx_model))


class A1Env(Env):
    """Unitree A1 on flat ground or a terrain grid, with a pluggable 1 kHz controller (PD or RL2AC)."""

    def __init__(self, config: Optional[EnvConfig] = None, ctrl_params: Optional[ctrl_lib.Params] = None, **overrides):
        config = config or EnvConfig()
        if overrides:
            config = _apply_overrides(config, overrides)
        self.config = config
        # Flat keeps the plane (4 sphere-plane contacts); a terrain puts its tile grid in an hfield.
        self.terrain = None if config.terrain == "flat" else terrain_lib.make_grid(
            config.terrain, config.terrain_levels, config.terrain_tile_size, config.terrain_scale, config.terrain_seed)
        self.mj_model = a1_model.load_mj_model() if self.terrain is None else terrain_lib.mj_model(self.terrain)
        self.ids = a1_model.model_ids(self.mj_model)
        self.mj_model.opt.timestep = config.sim_dt
        self.mj_model.opt.iterations = config.solver_iterations
        self.mj_model.opt.ls_iterations = config.ls_iterations
        self.mj_model.opt.impratio = config.impratio
        if not config.knee_collision:  # feet-only contacts, as before (ablation / benchmarks)
            self.mj_model.geom_contype[self.ids.knee_geoms] = 0
            self.mj_model.geom_conaffinity[self.ids.knee_geoms] = 0
        self.mjx_model = a1_model.load_mjx_model(self.mj_model)
        if self.terrain is not None:
            # The heights the env samples are the hfield's own numbers: physics and h_t agree.
            self.heights = terrain_lib.heights_of(self.mjx_model, self.ids.floor_geom)  # [ny, nx]
            self._tile_centres = jnp.asarray(self.terrain.centres(), jnp.float32)  # [levels, cols, 2]
            fric = self.terrain.friction
            self._tile_friction = jnp.asarray(fric) if np.any(fric > 0) else None  # [levels, cols]
            home = mujoco.MjData(self.mj_model)
            mujoco.mj_resetDataKeyframe(self.mj_model, home, self.mj_model.key(c.HOME_KEYFRAME).id)
            mujoco.mj_kinematics(self.mj_model, home)
            self._home_feet = jnp.asarray(home.geom_xpos[self.ids.foot_geoms, :2] - home.qpos[:2], jnp.float32)  # [4, 2]
        self.law = laws.get(config.controller)
        self.ctrl_params = ctrl_params or self.law.make_params(
            config.kp, config.kd, c.TORQUE_LIMIT, config.variant, **self._law_defaults()
        )
        if not isinstance(self.ctrl_params, self.law.params):
            raise ValueError(f"ctrl_params is a {type(self.ctrl_params).__module__}.{type(self.ctrl_params).__name__}; "
                             f"controller={config.controller!r} takes {self.law.params.__module__}.{self.law.params.__name__}")
        law_dt = getattr(self.ctrl_params, "dt", None)
        if isinstance(law_dt, (int, float)) and abs(law_dt - config.sim_dt) > 1e-12:
            raise ValueError(f"ctrl_params.dt={law_dt!r} differs from EnvConfig.sim_dt={config.sim_dt!r}: "
                             f"build the params with dt={config.sim_dt!r}")
        law_policy_dt = getattr(self.ctrl_params, "policy_dt", None)
        if isinstance(law_policy_dt, (int, float)) and abs(law_policy_dt - self.dt) > 1e-12:
            raise ValueError(f"ctrl_params.policy_dt={law_policy_dt!r} differs from the env's policy step "
                             f"sim_dt * n_substeps = {self.dt!r}: build the params with policy_dt={self.dt!r}")
        if getattr(self.ctrl_params, "variant", config.variant) != config.variant:
            raise ValueError(
                f"ctrl_params.variant={self.ctrl_params.variant!r} differs from EnvConfig.variant={config.variant!r}"
            )
        self.q_default = jnp.asarray(c.Q_DEFAULT, jnp.float32)
        jnt = self.mj_model.jnt_range[1:]  # [12, 2], the free joint first
        self._soft_limits = tuple(jnp.asarray(x, jnp.float32) for x in rewards.soft_limits(jnt[:, 0], jnt[:, 1]))
        self._home_qpos = jnp.asarray(self.mj_model.key(c.HOME_KEYFRAME).qpos, jnp.float32)
        self._data0 = _forward_at_qpos0(self.mjx_model)  # compiled once per model layout, not per env
        self._data0 = self._data0.replace(qpos=self._home_qpos)
        self._noise = jnp.concatenate(
            [
                jnp.full(3, NOISE_ANG_VEL * OBS_SCALE_ANG_VEL),
                jnp.full(3, NOISE_GRAVITY),
                jnp.zeros(3),
                jnp.full(12, NOISE_DOF_POS),
                jnp.full(12, NOISE_DOF_VEL * OBS_SCALE_DOF_VEL),
                jnp.zeros(12),
            ]
        )

    def _law_defaults(self) -> dict:
        """The A1's settings of the alternative laws (the compensators experiment's grids tune them): DOB's nominal
        inertia J_n is the joint-space mass matrix diagonal at the home pose."""
        step = {"dt": self.config.sim_dt} if "dt" in {f.name for f in dataclasses.fields(self.law.params)} else {}
        if self.law.params in (dob_lib.Params, integral_lib.Params):
            step["policy_dt"] = self.dt  # the ramp of the reference for now (rl2ac_jax/reference.py)
        if self.law.params is dob_lib.Params:
            return dict(inertia=a1_model.nominal_inertia(self.mj_model), cutoff=c.DOB_CUTOFF, d_max=c.DOB_D_MAX, **step)
        if self.law.params is integral_lib.Params:
            return dict(ki=c.INTEGRAL_KI, tau_i_max=c.INTEGRAL_TAU_MAX, **step)
        return step

    # ---- sizes ----------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return self.config.sim_dt * self.config.n_substeps

    @property
    def action_size(self) -> int:
        return 24 if self.law.uses_q_ref else 12

    @property
    def observation_size(self):
        obs = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs
        return jax.tree_util.tree_map(lambda x: x.shape, obs)

    @property
    def backend(self) -> str:
        return "mjx"

    def tile(self, type_name: str, level: int = -1) -> np.ndarray:
        """(level, column) int32 [2] of a tile type of this env's grid (level -1: the hardest).

        E.g. Fig. 9's 0.15 m stairs: A1Env(terrain="stairs").tile("stairs_up", -1); stack rows of
        these into [B, 2] for `VmapEnv.reset(..., tile=...)`.
        """
        if self.terrain is None:
            raise ValueError("EnvConfig.terrain='flat' has no tiles")
        return self.terrain.tile(type_name, level)

    # ---- reset ----------------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        return self.reset_with_model(self.mjx_model, rng)

    def reset_with(self, rng, disturbance=None, ctrl_params=None, command=None, tile=None) -> State:
        return self.reset_with_model(self.mjx_model, rng, disturbance, ctrl_params, command, tile=tile)

    def reset_with_model(
        self,
        model: mjx.Model,
        rng: jax.Array,
        disturbance: Optional[dist_lib.Disturbance] = None,
        ctrl_params: Optional[ctrl_lib.Params] = None,
        command: Optional[jax.Array] = None,
        adapt: Optional[jax.Array] = None,
        tile: Optional[jax.Array] = None,
    ) -> State:
        """A new episode. `model` may carry this robot's payload / Table II fields.

        disturbance: step-level disturbance of this robot (default: none); its payload must
          already be in `model` (disturbance.batch_model). ctrl_params: RL2AC settings (default:
          the env's). command: a fixed [3] (vx, vy, yaw rate) command, else sampled per episode
          from the config ranges (and resampled every command_resample_steps). adapt: 1 (default)
          or 0; 0 gates RL2AC's compensation off (K_hat stays 0, tau is exactly PD), so one
          batch can hold Baseline and Proposed robots in one jitted program. tile: this robot's
          (level, column) int32 [2] on the terrain grid (`A1Env.tile`), else drawn at random
          (levels [0, curriculum_init_level] with the curriculum); ignored on flat ground.
        """
        disturbance = dist_lib.none() if disturbance is None else disturbance
        ctrl_params = self.ctrl_params if ctrl_params is None else ctrl_params
        fixed = jnp.float32(0.0) if command is None else jnp.float32(1.0)
        command = jnp.zeros(3) if command is None else jnp.asarray(command, jnp.float32)
        info = {
            "disturbance": disturbance,
            "ctrl_params": ctrl_params,
            "fixed_command": fixed,
            "command": command,
            "adapt": jnp.float32(1.0) if adapt is None else jnp.asarray(adapt, jnp.float32),
            "tile": jnp.zeros(2, jnp.int32) if tile is None else jnp.asarray(tile, jnp.int32),
        }
        if self.terrain is not None and tile is None:
            cfg = self.config
            top = cfg.curriculum_init_level if cfg.curriculum else None
            info["tile"] = terrain_lib.sample_tile(jax.random.fold_in(rng, 1), self.terrain.levels, self.terrain.cols, top)
        state = self._new_episode(model, rng, info)
        if self.config.auto_reset and self.config.random_initial_step:
            step = jax.random.randint(jax.random.fold_in(rng, 2), (), 0, self.config.episode_length)
            state = state.replace(info={**state.info, "step": step.astype(jnp.int32)})
        return state

    def _new_episode(self, model, rng, keep: dict) -> State:
        cfg = self.config
        rng, k_q, k_cmd, k_act, k_push, k_yaw = jax.random.split(rng, 6)
        q = self.q_default + jax.random.uniform(k_q, (12,), minval=-1.0, maxval=1.0) * cfg.init_joint_noise
        yaw = jax.random.uniform(k_yaw, (), minval=-np.pi, maxval=np.pi)
        qpos = self._home_qpos.at[3:7].set(jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)]))
        qpos = qpos.at[7:19].set(q)
        if self.terrain is not None:
            qpos = qpos.at[0:3].set(self._spawn_position(keep["tile"], yaw))
        qvel = jnp.zeros(self.mj_model.nv, jnp.float32)
        if cfg.init_base_vel > 0:  # free joint: world linear, body angular velocity
            twist = jax.random.uniform(jax.random.fold_in(rng, 7), (6,), minval=-1.0, maxval=1.0)
            qvel = qvel.at[0:6].set(twist * cfg.init_base_vel)
        heading = self._sample_heading(k_cmd)
        command = jnp.where(keep["fixed_command"] > 0, keep["command"],
                            self._follow_heading(self._sample_command(k_cmd, keep["tile"]), heading, yaw))
        act = randomize.sample_actuator(k_act) if cfg.randomize_actuator else actuator.nominal()
        dist = keep["disturbance"]
        push = jax.random.uniform(k_push, (3,), minval=-1.0, maxval=1.0) * jnp.array([1.0, 1.0, 0.0]) * cfg.push_force_max
        dist = dist.replace(push_force=jnp.where(cfg.push_force_max > 0, push, dist.push_force))
        data = self._data0.replace(
            qpos=qpos,
            qvel=qvel,
            ctrl=jnp.zeros(12),
            qfrc_applied=jnp.zeros(self.mj_model.nv).at[6:18].set(dist.joint_torque),
            xfrc_applied=jnp.zeros((self.mj_model.nbody, 6)).at[self.ids.trunk_body, :3].set(dist.push_force),
        )
        data = mjx.kinematics(model, data)  # this pose's feet (foot_xy; reward's foot speed)
        data = mjx.collision(model, data)  # and its contacts: the first substep's stance (not the template's)
        zeros12 = jnp.zeros(12)
        obs_now = self._policy_obs(qpos, qvel, command, zeros12)
        history = jnp.tile(obs_now, (HISTORY, 1))
        info = {
            "rng": rng,
            "command": command,
            "heading": heading,
            "fixed_command": keep["fixed_command"],
            "adapt": keep["adapt"],
            "step": jnp.int32(0),
            "last_act": zeros12,
            "last_last_act": zeros12,
            "last_qd": zeros12,
            "history": history,
            "foot_xy": a1_model.foot_positions(data, self.ids)[:, :2],
            "feet_air_time": jnp.zeros(4),
            "last_contact": jnp.ones(4),
            "ctrl": self.law.init(keep["ctrl_params"], 12),
            "ctrl_params": keep["ctrl_params"],
            "actuator": act,
            "disturbance": dist,
            "tau_meas": zeros12,
            "q_ref": q,
            "truncation": jnp.float32(0.0),
            "tile": keep["tile"],
            "off_tile": jnp.float32(0.0),
        }
        obs = self._obs(qpos, qvel, history, dist)
        metrics = {f"reward/{k}": jnp.float32(0.0) for k in rewards.TERMS}
        metrics.update({f"termination/{k}": jnp.float32(0.0) for k in self.termination_rules()})
        metrics.update(vx=jnp.float32(0.0), fall=jnp.float32(0.0), off_tile=jnp.float32(0.0),
                       **self._tile_metrics(keep["tile"]))
        return State(data, obs, jnp.float32(0.0), jnp.float32(0.0), metrics, info)

    def _tile_metrics(self, tile) -> dict:
        """terrain_level (the tile's level) and, per column type of the grid, terrain_on/<type>
        (1 on that type) and terrain_level/<type> (the level there, else 0): train/rollout.py
        turns them into the curriculum's mean level overall and per type."""
        level = tile[0].astype(jnp.float32)
        out = {"terrain_level": level}
        types = self.terrain.types if self.terrain is not None else ()
        for name in dict.fromkeys(types):  # a type's columns together (mixed_stairs repeats some)
            on = jnp.any(tile[1] == jnp.array([j for j, t in enumerate(types) if t == name])).astype(jnp.float32)
            out[f"terrain_on/{name}"], out[f"terrain_level/{name}"] = on, on * level
        return out

    def _sample_command(self, key, tile=None):
        """A (vx, vy, yaw rate) command [3], uniform in the config's ranges; on a stairs column
        of the grid (tile [2]: level, column) vx, vy from stairs_command_x / _y where given."""
        cfg = self.config
        lo = jnp.array([cfg.command_x[0], cfg.command_y[0], cfg.command_yaw[0]])
        hi = jnp.array([cfg.command_x[1], cfg.command_y[1], cfg.command_yaw[1]])
        if tile is not None and self.terrain is not None and (cfg.stairs_command_x or cfg.stairs_command_y):
            x = cfg.stairs_command_x or cfg.command_x
            y = cfg.stairs_command_y or cfg.command_y
            stairs = jnp.array([t.startswith("stairs") for t in self.terrain.types])[tile[1]]
            lo = jnp.where(stairs, jnp.array([x[0], y[0], cfg.command_yaw[0]]), lo)
            hi = jnp.where(stairs, jnp.array([x[1], y[1], cfg.command_yaw[1]]), hi)
        return jax.random.uniform(key, (3,), minval=lo, maxval=hi)

    def _sample_heading(self, key) -> jax.Array:
        """A target heading [] (rad) in [-pi, pi); 0 when command_mode does not use one."""
        if not self.config.heading_command:
            return jnp.float32(0.0)
        return jax.random.uniform(jax.random.fold_in(key, 1), (), minval=-np.pi, maxval=np.pi)

    def _follow_heading(self, command, heading, yaw):
        """command [3] with its yaw rate clip(0.5 wrap(heading - yaw)) in heading mode, else as is."""
        if not self.config.heading_command:
            return command
        error = jnp.arctan2(jnp.sin(heading - yaw), jnp.cos(heading - yaw))
        lo, hi = self.config.command_yaw
        return command.at[2].set(jnp.clip(HEADING_GAIN * error, lo, hi))

    def _spawn_position(self, tile, yaw):
        """Base position [3] at the tile's centre, lowest foot on the highest ground under a foot."""
        xy = self._tile_centres[tile[0], tile[1]]
        cos, sin = jnp.cos(yaw), jnp.sin(yaw)
        feet = xy + self._home_feet @ jnp.array([[cos, -sin], [sin, cos]]).T  # [4, 2]
        return jnp.concatenate([xy, (self._home_qpos[2] + jnp.max(self.ground_height(feet)))[None]])

    # ---- observations ---------------------------------------------------------------------
    def _policy_obs(self, qpos, qvel, command, last_act):
        quat = qpos[3:7]
        gravity = a1_model.quat_rotate_inv(quat, jnp.array([0.0, 0.0, -1.0]))
        return jnp.concatenate(
            [
                qvel[3:6] * OBS_SCALE_ANG_VEL,  # free joint: body-frame angular velocity
                gravity,
                command * jnp.asarray(COMMAND_SCALE),
                qpos[7:19] - self.q_default,
                qvel[6:18] * OBS_SCALE_DOF_VEL,
                last_act,
            ]
        )

    def _obs(self, qpos, qvel, history, dist):
        v_body = a1_model.quat_rotate_inv(qpos[3:7], qvel[0:3])
        privileged = jnp.concatenate([v_body, dist.push_force, self.height_scan(qpos)])
        return {
            "state": history[0],
            "history": history.reshape(-1),
            "privileged": privileged,
            "velocity": v_body,
            "q": qpos[7:19] - self.q_default,
        }

    def height_scan(self, qpos):
        """h_t [187]: terrain height around the base relative to the ground under it (flat: 0).

        legged_gym's measured_heights grid, SCAN_X (17, -0.8..0.8 m forward) x SCAN_Y (11,
        -0.5..0.5 m left) in the base's yaw frame, x-major (point k = (SCAN_X[k // 11],
        SCAN_Y[k % 11])), sampled from the hfield's heights on its own triangles (MJX has no ray
        cast against hfields; terrain.sample), minus the ground height under the base origin.
        """
        if self.terrain is None:
            return jnp.zeros(NUM_SCAN)
        points = terrain_lib.scan_points(qpos[:2], a1_model.yaw(qpos[3:7]), SCAN_X, SCAN_Y)  # [187, 2]
        return self.ground_height(points) - self.ground_height(qpos[:2])

    def base_height(self, qpos):
        """Trunk origin above the terrain []: on a terrain, legged_gym's root z minus the mean of
        the 187 scanned heights (smooth across stair risers, where the point under the base
        jumps by a step height); on flat ground, qpos z."""
        height = qpos[2] - self.ground_height(qpos[:2])
        if self.terrain is None:
            return height
        return height - jnp.mean(self.height_scan(qpos))

    def ground_height(self, xy):
        """Terrain height at world points xy [..., 2] -> [...] (flat: 0; else the hfield surface)."""
        if self.terrain is None:
            return jnp.zeros(xy.shape[:-1])
        return terrain_lib.sample(self.heights, self.terrain.scale, xy)

    # ---- step -----------------------------------------------------------------------------
    def step(self, state: State, action: jax.Array) -> State:
        return self.step_with_model(self.mjx_model, state, action)

    def step_with_model(self, model: mjx.Model, state: State, action: jax.Array) -> State:
        """One 50 Hz policy step: substeps, then reward, termination and (optionally) auto-reset."""
        cfg, info = self.config, state.info
        raw = jnp.clip(action[:12], -cfg.action_clip, cfg.action_clip)
        a = self.q_default + c.ACTION_SCALE * raw
        q_ref = self.q_default + action[12:24] if self.law.uses_q_ref else a
        tile = info["tile"]
        if self.terrain is not None and self._tile_friction is not None:
            model = terrain_lib.with_friction(model, self._tile_friction[tile[0], tile[1]])  # Fig. 22 tiles
        # the disturbance as it acts in this step: its step-level parts switch on in the first
        # policy step that starts at dist.onset (to the nearest step; the half step absorbs the
        # float32 rounding of step * dt)
        dist_now = dist_lib.active(info["disturbance"], (info["step"] + 0.5) * self.dt)
        data = state.pipeline_state
        data = data.replace(qfrc_applied=data.qfrc_applied.at[6:18].set(dist_now.joint_torque),
                            xfrc_applied=data.xfrc_applied.at[self.ids.trunk_body, :3].set(dist_now.push_force))
        data, ctrl, tau_meas = self.substeps(model, data, {**info, "disturbance": dist_now}, a, q_ref)
        external = dist_now.joint_torque if cfg.measured_torque_includes_external else 0.0

        # ---- after the policy step: observation, reward, termination ----
        qpos, qvel = data.qpos, data.qvel
        feet = a1_model.foot_positions(data, self.ids)  # [4, 3], one substep behind
        contact = a1_model.foot_contact(model, data, ids=self.ids)  # [4]
        contact_filt = jnp.maximum(contact, info["last_contact"])  # legged_gym: contact | last
        first_contact = (info["feet_air_time"] > 0) * contact_filt
        air_time = info["feet_air_time"] + self.dt
        height = self.base_height(qpos)  # [] once: on a terrain it costs a 187-point scan
        terms = self.reward_terms(
            data, info, raw, tau_meas - external, feet, air_time, first_contact, height)
        weighted = {k: w * terms[k] * self.dt for k, w in cfg.reward.weights().items()}
        reward = rewards.total(weighted, cfg.reward.only_positive)
        rules = self.termination(data, height)
        fell = functools.reduce(jnp.logical_or, rules.values())

        step_count = info["step"] + 1
        if self.terrain is None:
            off_tile, from_spawn = jnp.bool_(False), None
        else:  # left its tile's square: a truncation, respawned on its tile by the auto-reset
            from_spawn = qpos[:2] - self._tile_centres[tile[0], tile[1]]
            off_tile = jnp.any(jnp.abs(from_spawn) > self.terrain.tile_size / 2) & ~fell
        truncated = ((step_count >= cfg.episode_length) | off_tile) & ~fell
        done = (fell | truncated).astype(jnp.float32)

        rng, k_noise, k_cmd, k_reset = jax.random.split(info["rng"], 4)
        cmd = info["command"]
        resample = (step_count % cfg.command_resample_steps == 0) & (info["fixed_command"] == 0)
        cmd = jnp.where(resample, self._sample_command(k_cmd, tile), cmd)
        heading = jnp.where(resample, self._sample_heading(k_cmd), info["heading"])
        cmd = jnp.where(info["fixed_command"] > 0, cmd, self._follow_heading(cmd, heading, a1_model.yaw(qpos[3:7])))
        obs_now = self._policy_obs(qpos, qvel, cmd, raw)
        obs_now = obs_now + cfg.obs_noise * self._noise * jax.random.uniform(k_noise, (OBS_SIZE,), minval=-1.0, maxval=1.0)
        history = jnp.concatenate([obs_now[None], info["history"][:-1]], axis=0)

        new_info = dict(info)
        new_info.update(
            rng=rng,
            command=cmd,
            heading=heading,
            step=step_count,
            last_act=raw,
            last_last_act=info["last_act"],
            last_qd=qvel[6:18],
            history=history,
            foot_xy=feet[:, :2],
            feet_air_time=air_time * (1.0 - contact_filt),
            last_contact=contact,
            ctrl=ctrl,
            tau_meas=tau_meas,
            q_ref=q_ref,
            truncation=truncated.astype(jnp.float32),
            off_tile=off_tile.astype(jnp.float32),
        )
        metrics = {f"reward/{k}": v for k, v in weighted.items()}
        metrics.update({f"termination/{k}": v.astype(jnp.float32) for k, v in rules.items()})
        metrics.update(vx=a1_model.quat_rotate_inv(qpos[3:7], qvel[0:3])[0], fall=fell.astype(jnp.float32),
                       off_tile=off_tile.astype(jnp.float32), **self._tile_metrics(tile))
        out = State(data, self._obs(qpos, qvel, history, dist_now), reward, done, metrics, new_info)
        if not cfg.auto_reset:
            return out
        return self.auto_reset(model, out, info, k_reset, from_spawn)

    def substeps(self, model, data, info, a, q_ref):
        """The 1 kHz loop: n_substeps x (controller -> actuator -> mjx.step); (data, ctrl, tau_meas)."""
        cfg, law = self.config, self.law
        act, dist = info["actuator"], info["disturbance"]
        kp, kd = cfg.kp * act.kp_factor, cfg.kd * act.kd_factor
        params = info["ctrl_params"].replace(kp=kp, kd=kd)
        strength = act.motor_strength * dist.motor_strength
        external = dist.joint_torque if cfg.measured_torque_includes_external else 0.0

        def substep(carry, _):
            data, ctrl, tau_meas = carry
            q, qd = data.qpos[7:19], data.qvel[6:18]
            if not law.needs_stance:  # PD: no contact test
                stance = jnp.zeros(12)
            elif law.gated:
                stance = jnp.repeat(a1_model.foot_contact(model, data, ids=self.ids), 3) * info["adapt"]
            else:
                stance = jnp.ones(12) * info["adapt"]
            ctrl, tau = law.step(params, ctrl, a, q_ref, q, qd, tau_meas, stance)  # rl2ac_jax/laws.py
            tau = actuator.deliver(tau, qd, strength, dist.joint_friction, dist.joint_damping, c.TORQUE_LIMIT)
            data = mjx.step(model, data.replace(ctrl=tau))
            return (data, ctrl, tau + external), None

        if cfg.remat_substeps:
            substep = jax.checkpoint(substep)
        carry = (data, info["ctrl"], info["tau_meas"])
        (data, ctrl, tau_meas), _ = jax.lax.scan(substep, carry, None, cfg.n_substeps)
        return data, ctrl, tau_meas

    def reward_terms(self, data, info, raw, tau, feet, air_time, first_contact, height=None) -> dict:
        """Every reward term, unweighted (rewards.py): Table I's and legged_gym's additions.

        raw [12]: this step's clipped action; tau [12]: the delivered torque of the last
        substep; feet [4, 3]: foot centres; air_time [4], first_contact [4]: feet air time;
        height: base_height(qpos) if already computed.
        """
        cfg = self.config
        qpos, qvel = data.qpos, data.qvel
        quat = qpos[3:7]
        v_body = a1_model.quat_rotate_inv(quat, qvel[0:3])
        w_body = qvel[3:6]
        gravity = a1_model.quat_rotate_inv(quat, jnp.array([0.0, 0.0, -1.0]))
        qd = qvel[6:18]
        foot_z = feet[:, 2] - c.FOOT_RADIUS - self.ground_height(feet[:, :2])
        foot_v = (feet[:, :2] - info["foot_xy"]) / self.dt
        cmd = info["command"]
        return {
            "tracking_lin_vel": rewards.tracking_lin_vel(v_body[:2], cmd[:2], cfg.reward.tracking_sigma),
            "tracking_ang_vel": rewards.tracking_ang_vel(w_body[2], cmd[2], cfg.reward.tracking_sigma),
            "lin_vel_z": rewards.lin_vel_z(v_body[2]),
            "ang_vel_xy": rewards.ang_vel_xy(w_body[:2]),
            "orientation": rewards.orientation(gravity[:2]),
            "dof_acc": rewards.dof_acc((qd - info["last_qd"]) / self.dt),
            "joint_power": rewards.joint_power(tau, qd),
            "base_height": rewards.base_height(self.base_height(qpos) if height is None else height,
                                               cfg.base_height_target),
            "foot_clearance": rewards.foot_clearance(foot_z, foot_v, cfg.foot_clearance_target),
            "action_rate": rewards.action_rate(raw, info["last_act"]),
            "action_smoothness": rewards.action_smoothness(raw, info["last_act"], info["last_last_act"]),
            "power_distribution": rewards.power_distribution(tau, qd),
            "feet_air_time": rewards.feet_air_time(air_time, first_contact, cmd[:2]),
            "collision": rewards.collision(a1_model.knee_contact(data, ids=self.ids)),
            "dof_pos_limits": rewards.dof_pos_limits(qpos[7:19], *self._soft_limits),
        }

    def termination_rules(self) -> tuple[str, ...]:
        """Names of the active fall rules (EnvConfig)."""
        rules = (("height",) if self.config.fall_height > 0 else ()) + ("tilt",)
        rules += ("trunk_contact",) if self.config.trunk_contact else ()
        return rules + (("knee",) if self.config.knee_height > 0 else ()) + ("nonfinite",)

    def termination(self, data, height=None) -> dict:
        """Each active fall rule -> bool []: a fall is any of them (a kneeling robot trips none).

        height: base_height(data.qpos) if already computed."""
        cfg = self.config
        qpos = data.qpos
        gravity = a1_model.quat_rotate_inv(qpos[3:7], jnp.array([0.0, 0.0, -1.0]))
        rules = {}
        if cfg.fall_height > 0:  # 0: off (the evaluation's rule, eval.programs.EVAL_FALL_HEIGHT)
            rules["height"] = (self.base_height(qpos) if height is None else height) < cfg.fall_height
        rules["tilt"] = gravity[2] > -jnp.cos(cfg.tilt_limit)
        if cfg.trunk_contact:
            corners = a1_model.trunk_corners(data, self.ids)  # [8, 3]
            rules["trunk_contact"] = jnp.min(corners[:, 2] - self.ground_height(corners[:, :2])) < cfg.trunk_contact_height
        if cfg.knee_height > 0:
            knees = a1_model.knee_positions(data, self.ids)
            rules["knee"] = jnp.min(knees[:, 2] - self.ground_height(knees[:, :2])) < cfg.knee_height
        rules["nonfinite"] = ~(jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(data.qvel)))  # diverged: a fall
        return rules

    def auto_reset(self, model, out: State, info: dict, k_reset, from_spawn) -> State:
        """Where out.done: a fresh episode (same disturbance, command mode and tile, or the
        curriculum's next level); the finished transition's reward, done and flags are kept."""
        cfg = self.config
        keep, tile = info, info["tile"]
        if cfg.curriculum:  # the next episode's level, from this one's walk (legged_gym)
            k_reset, k_level = jax.random.split(k_reset)
            level = terrain_lib.curriculum_level(
                tile[0], jnp.linalg.norm(from_spawn), out.info["command"][:2], k_level, tile_size=self.terrain.tile_size,
                episode_s=cfg.episode_length * self.dt, levels=self.terrain.levels)
            keep = dict(info, tile=tile.at[0].set(level))
        fresh = self._new_episode(model, k_reset, keep)
        fresh_info = dict(fresh.info)
        fresh_info["truncation"] = out.info["truncation"]  # the finished transition's flags
        fresh_info["off_tile"] = out.info["off_tile"]
        pick = lambda x, y: jnp.where(out.done > 0, x, y)  # noqa: E731
        return State(
            jax.tree_util.tree_map(pick, fresh.pipeline_state, out.pipeline_state),
            jax.tree_util.tree_map(pick, fresh.obs, out.obs),
            out.reward,
            out.done,
            out.metrics,
            jax.tree_util.tree_map(pick, fresh_info, out.info),
        )


class VmapEnv:
    """A batch of robots with per-robot model fields: `jax.vmap(step, in_axes=(in_axes, 0, 0))`.

    model/in_axes: a batched mjx.Model and its in_axes (randomize.randomize_model,
    disturbance.batch_model); None: the env's nominal model for every robot.
    """

    def __init__(self, env: A1Env, model=None, in_axes=None):
        self.env = env
        self.model = env.mjx_model if model is None else model
        self.in_axes = None if model is None else in_axes
        self._step = jax.vmap(env.step_with_model, in_axes=(self.in_axes, 0, 0))

    @property
    def unwrapped(self):
        return self.env

    @property
    def action_size(self):
        return self.env.action_size

    @property
    def observation_size(self):
        return self.env.observation_size

    def reset(self, rng, disturbance=None, ctrl_params=None, ctrl_axes=None, command=None, adapt=None,
              tile=None) -> State:
        """A batch of new episodes.

        rng [B, 2]; disturbance: None or batched [B] (disturbance.stack; its payloads must be in
        this VmapEnv's model); ctrl_params: RL2AC settings, shared by every robot unless
        ctrl_axes (controller.vmap_axes) marks fields batched [B]; command: a fixed [3] for all
        robots, [B, 3] per robot, or None (sampled per episode); adapt: None or [B] 0/1
        (0: RL2AC's compensation off for that robot); tile: None (random per robot), a (level,
        column) [2] for all robots or [B, 2] per robot (`A1Env.tile`), kept across auto-resets.
        """
        B = rng.shape[0]
        ctrl_params = self.env.ctrl_params if ctrl_params is None else ctrl_params
        dist_axes = None if disturbance is None else 0
        fixed = command is not None
        cmd = jnp.broadcast_to(jnp.asarray(command if fixed else jnp.zeros(3), jnp.float32), (B, 3))
        adapt = jnp.ones(B) if adapt is None else jnp.asarray(adapt, jnp.float32)
        has_tile = tile is not None
        tile = jnp.broadcast_to(jnp.asarray(tile if has_tile else jnp.zeros(2), jnp.int32), (B, 2))
        reset = jax.vmap(
            lambda m, k, d, p, c, g, t: self.env.reset_with_model(
                m, k, d, p, c if fixed else None, g, t if has_tile else None),
            in_axes=(self.in_axes, 0, dist_axes, ctrl_axes, 0, 0, 0),
        )
        return reset(self.model, rng, disturbance, ctrl_params, cmd, adapt, tile)

    def step(self, state: State, action: jax.Array) -> State:
        return self._step(self.model, state, action)


def training_env(env: A1Env, num_envs: int, rng: jax.Array) -> VmapEnv:
    """`num_envs` robots with Table II model randomization, fixed per env slot (legged_gym)."""
    model, in_axes = randomize.randomize_model(env.mjx_model, jax.random.split(rng, num_envs))
    return VmapEnv(env, model, in_axes)
