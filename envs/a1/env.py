"""The A1 locomotion env on MJX: one policy step = the policy acts once, then 20 substeps at 1 kHz.

    policy action (50 Hz) ─► a = q_default + 0.25 clip(action) ─┐
                                                                 ▼   jax.lax.scan, 20 x 1 ms
                               law.step (rl2ac_jax/laws.py) ─► actuator ─► mjx.step

A brax `Env` for one robot (`jax.vmap` it, or use `VmapEnv`, envs/a1/wrappers.py), registered
as "rl2ac_a1": `brax.envs.get_environment("rl2ac_a1", law="rl2ac")`. Its settings are
`EnvConfig` (envs/a1/config.py), its velocity commands envs/a1/commands.py. `State.pipeline_state` is the
`mjx.Data` (so `pipeline_state.qpos[2]` is the trunk height).

Action layout (documented side input for q_ref):
- law "pd": action [12]; joint targets a = q_default + 0.25 * clip(action, +-10).
- law "rl2ac" (and every law that uses q_ref: "rl2ac_ungated", "integral", "dob"): action
  [24] = [policy action (12), q_r - q_default (12)], where q_r is the CENet's estimate of q_{t+1}
  (radians, relative to the default pose; rl2ac_jax.policy returns it).

Observations (Section V-A): envs/a1/observations.py (o_t, the history, the privileged part and
the CENet's targets). Episodes end on a fall (envs/a1/termination.py: trunk contact, tilt, the
trunk too low, a knee too low, a diverged state) or at episode_length steps (truncated:
`info["truncation"] = 1`, kept apart from a fall). The env resets itself on done, with a fresh
command and fresh Table II actuator factors, keeping the robot's disturbance and law
settings (EnvConfig.auto_reset=False turns this off for evaluation). With auto_reset (training)
the first episode of each robot starts at a random step (legged_gym's init_at_random_ep_len), so
resets and command resamples do not all fall on the same steps.

Commands: envs/a1/commands.py (uniform per episode, heading or yaw-rate mode, fixed in
evaluation).

Contacts: the feet and the knees (spheres) collide with the floor; the knees' contacts are
penalized (reward "collision"), not terminated on. Trunk contact is geometric (its box's corners,
`model.trunk_corners`): the episode ends on it, so it is never simulated.

Reward (`reward_terms`, envs/a1/rewards.py): Table I's twelve terms plus legged_gym's feet air
time, knee collision and joint-limit terms, weights in EnvConfig.reward (rewards.RewardConfig),
the total clipped at 0 (legged_gym's only_positive_rewards) unless reward.only_positive=False.

Terrain: the env asks its ground (envs/a1/ground.py: `Flat` or `Tiled`, one interface) for
heights, tiles, spawn points, friction and whether a robot left its tile; ground.py says how
tiles, spawns, leaving a tile and the curriculum work.

The module stays one class over 400 lines: reset, the 50 Hz step and its 1 kHz substeps share
the State's layout (info's keys, the law's state, the history), and the pieces that stand alone
are in config.py, commands.py, observations.py, rewards.py, termination.py, ground.py and
wrappers.py.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from mujoco import mjx

from envs.a1 import actuator
from envs.a1 import commands
from envs.a1 import constants as c
from envs.a1 import disturbance as dist_lib
from envs.a1 import ground as ground_lib
from envs.a1 import model as a1_model
from envs.a1 import observations
from envs.a1 import randomize
from envs.a1 import rewards
from envs.a1 import terrain as terrain_lib
from envs.a1 import termination as termination_lib
from envs.a1 import config as config_lib
from envs.a1.config import (COMMAND_MODES, HEADING_GAIN, CommandConfig, EnvConfig, SimConfig,  # noqa: F401
                             TerminationConfig, TerrainConfig, default_config)
from envs.a1.wrappers import VmapEnv, training_env  # noqa: F401  (importable from here, as before)
from rl2ac_jax import controller as ctrl_lib
from rl2ac_jax import dob as dob_lib
from rl2ac_jax import integral as integral_lib
from rl2ac_jax import laws

from envs.a1.observations import (  # noqa: F401  (importable from here, as before)
    COMMAND_SCALE, HISTORY, NOISE_ANG_VEL, NOISE_DOF_POS, NOISE_DOF_VEL, NOISE_GRAVITY, NUM_SCAN, OBS_SCALE_ANG_VEL,
    OBS_SCALE_DOF_VEL, OBS_SIZE, PRIVILEGED_SIZE, SCAN_X, SCAN_Y)


def _reset_template(mjx_model: mjx.Model) -> mjx.Data:
    """A fresh mjx.Data: the template every reset fills in (qpos, qvel, the applied forces), then
    runs kinematics and collision on. The fields that only mjx.forward derives (qacc, sensordata,
    the mass matrix, efc_*) stay zero in the reset state; every step's mjx.step computes them
    first, and a rollout from this template is bit-identical to one from mjx.forward at qpos0's
    (which took one 3-5 s compile per model layout on a 2-core CPU and tracing per env)."""
    return mjx.make_data(mjx_model)


class A1Env(Env):
    """Unitree A1 on flat ground or a terrain grid, with a pluggable 1 kHz controller (PD or RL2AC)."""

    def __init__(self, config: Optional[EnvConfig] = None, ctrl_params: Optional[ctrl_lib.Params] = None, **overrides):
        config = config or EnvConfig()
        if overrides:  # keywords: fields, groups as dicts, or the flat names (envs/a1/config.py replace)
            config = config_lib.replace(config, **overrides)
        self.config = config.check()
        # Flat keeps the plane (4 sphere-plane contacts); a terrain puts its tile grid in an hfield.
        self.ground = ground_lib.make(config.terrain.kind, config.terrain.levels, config.terrain.tile_size,
                                      config.terrain.scale, config.terrain.seed)
        self.terrain = self.ground.grid  # the terrain_lib.Grid (None on flat ground)
        self.mj_model = self.ground.mj_model()
        self.ids = a1_model.model_ids(self.mj_model)
        self.mj_model.opt.timestep = config.sim.dt
        self.mj_model.opt.iterations = config.sim.solver_iterations
        self.mj_model.opt.ls_iterations = config.sim.ls_iterations
        self.mj_model.opt.impratio = config.sim.impratio
        if not config.sim.knee_collision:  # feet-only contacts, as before (ablation / benchmarks)
            self.mj_model.geom_contype[self.ids.knee_geoms] = 0
            self.mj_model.geom_conaffinity[self.ids.knee_geoms] = 0
        self.mjx_model = a1_model.load_mjx_model(self.mj_model)
        self.law = laws.get(config.law)
        self.ctrl_params = ctrl_params or self.law.make_params(
            config.kp, config.kd, c.TORQUE_LIMIT, config.variant, **self._law_defaults()
        )
        if not isinstance(self.ctrl_params, self.law.params):
            raise ValueError(f"ctrl_params is a {type(self.ctrl_params).__module__}.{type(self.ctrl_params).__name__}; "
                             f"law={config.law!r} takes {self.law.params.__module__}.{self.law.params.__name__}")
        law_dt = getattr(self.ctrl_params, "dt", None)
        if isinstance(law_dt, (int, float)) and abs(law_dt - config.sim.dt) > 1e-12:
            raise ValueError(f"ctrl_params.dt={law_dt!r} differs from EnvConfig.sim.dt={config.sim.dt!r}: "
                             f"build the params with dt={config.sim.dt!r}")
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
        self.ground.bind(self.mj_model, self.mjx_model, self.ids, self._home_qpos)
        self.heights = self.ground.heights  # [ny, nx] the hfield's heights (None on flat ground)
        self._data0 = _reset_template(self.mjx_model)
        self._data0 = self._data0.replace(qpos=self._home_qpos)
        self._noise = observations.noise_scale()  # [45]

    def _law_defaults(self) -> dict:
        """The A1's settings of the alternative laws (the compensators experiment's grids tune them): DOB's nominal
        inertia J_n is the joint-space mass matrix diagonal at the home pose."""
        step = {"dt": self.config.sim.dt} if "dt" in {f.name for f in dataclasses.fields(self.law.params)} else {}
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
        return self.config.sim.dt * self.config.sim.n_substeps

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
        return self.ground.tile(type_name, level)

    # ---- reset ----------------------------------------------------------------------------
    def reset(
        self,
        rng: jax.Array,
        *,
        model: Optional[mjx.Model] = None,
        disturbance: Optional[dist_lib.Disturbance] = None,
        ctrl_params: Optional[ctrl_lib.Params] = None,
        command: Optional[jax.Array] = None,
        adapt: Optional[jax.Array] = None,
        tile: Optional[jax.Array] = None,
    ) -> State:
        """A new episode (brax's `reset(rng)`, with every part of it a keyword).

        model: this robot's mjx.Model (its payload / Table II fields; default the env's).
          disturbance: step-level disturbance of this robot (default: none); its payload must
          already be in `model` (disturbance.batch_model). ctrl_params: RL2AC settings (default:
          the env's). command: a fixed [3] (vx, vy, yaw rate) command, else sampled per episode
          from the config ranges (and resampled every command_resample_steps). adapt: 1 (default)
          or 0; 0 gates RL2AC's compensation off (K_hat stays 0, tau is exactly PD), so one
          batch can hold Baseline and Proposed robots in one jitted program. tile: this robot's
          (level, column) int32 [2] on the terrain grid (`A1Env.tile`), else drawn at random
          (levels [0, curriculum_init_level] with the curriculum); ignored on flat ground.
        """
        model = self.mjx_model if model is None else model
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
        if tile is None:
            cfg = self.config
            top = cfg.terrain.curriculum_init_level if cfg.terrain.curriculum else None
            info["tile"] = self.ground.sample_tile(jax.random.fold_in(rng, 1), top)
        state = self._new_episode(model, rng, info)
        if self.config.auto_reset and self.config.random_initial_step:
            step = jax.random.randint(jax.random.fold_in(rng, 2), (), 0, self.config.episode_length)
            state = state.replace(info={**state.info, "step": step.astype(jnp.int32)})
        return state

    def reset_with(self, rng, disturbance=None, ctrl_params=None, command=None, tile=None) -> State:
        """`reset` with the env's model (the older spelling)."""
        return self.reset(rng, disturbance=disturbance, ctrl_params=ctrl_params, command=command, tile=tile)

    def reset_with_model(self, model, rng, disturbance=None, ctrl_params=None, command=None, adapt=None,
                         tile=None) -> State:
        """`reset` with this robot's model (the older spelling; VmapEnv's)."""
        return self.reset(rng, model=model, disturbance=disturbance, ctrl_params=ctrl_params, command=command,
                          adapt=adapt, tile=tile)

    def _new_episode(self, model, rng, keep: dict) -> State:
        cfg = self.config
        rng, k_q, k_cmd, k_act, k_push, k_yaw = jax.random.split(rng, 6)
        q = self.q_default + jax.random.uniform(k_q, (12,), minval=-1.0, maxval=1.0) * cfg.init_joint_noise
        yaw = jax.random.uniform(k_yaw, (), minval=-np.pi, maxval=np.pi)
        qpos = self._home_qpos.at[3:7].set(jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)]))
        qpos = qpos.at[7:19].set(q)
        qpos = self.ground.spawn(qpos, keep["tile"], yaw)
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
        types = self.ground.types
        for name in dict.fromkeys(types):  # a type's columns together (mixed_stairs repeats some)
            on = jnp.any(tile[1] == jnp.array([j for j, t in enumerate(types) if t == name])).astype(jnp.float32)
            out[f"terrain_on/{name}"], out[f"terrain_level/{name}"] = on, on * level
        return out

    def _sample_command(self, key, tile=None):
        """A command [3] (commands.sample_command); on a stairs column of the grid (tile [2]:
        level, column) vx, vy from stairs_command_x / _y where given."""
        cfg = self.config
        stairs = None
        if tile is not None and (cfg.commands.stairs_x or cfg.commands.stairs_y):
            stairs = self.ground.stairs(tile)
        return commands.sample_command(cfg, key, stairs)

    def _sample_heading(self, key) -> jax.Array:
        return commands.sample_heading(self.config, key)

    def _follow_heading(self, command, heading, yaw):
        return commands.follow_heading(self.config, command, heading, yaw)

    # ---- observations ---------------------------------------------------------------------
    def _policy_obs(self, qpos, qvel, command, last_act):
        return observations.policy_obs(qpos, qvel, command, last_act, self.q_default)

    def _obs(self, qpos, qvel, history, dist):
        return observations.observation(qpos, qvel, history, dist.push_force, self.height_scan(qpos), self.q_default)

    def height_scan(self, qpos):
        """h_t [187]: terrain height around the base relative to the ground under it (flat: 0).

        legged_gym's measured_heights grid, SCAN_X (17, -0.8..0.8 m forward) x SCAN_Y (11,
        -0.5..0.5 m left) in the base's yaw frame, x-major (point k = (SCAN_X[k // 11],
        SCAN_Y[k % 11])), sampled from the hfield's heights on its own triangles (MJX has no ray
        cast against hfields; terrain.sample), minus the ground height under the base origin.
        """
        return self.ground.height_scan(qpos, SCAN_X, SCAN_Y)

    def base_height(self, qpos):
        """Trunk origin above the terrain []: on a terrain, legged_gym's root z minus the mean of
        the 187 scanned heights (smooth across stair risers, where the point under the base
        jumps by a step height); on flat ground, qpos z."""
        return self.ground.base_height(qpos, SCAN_X, SCAN_Y)

    def ground_height(self, xy):
        """Terrain height at world points xy [..., 2] -> [...] (flat: 0; else the hfield surface)."""
        return self.ground.height(xy)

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
        model = self.ground.with_friction(model, tile)  # Fig. 22 tiles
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
        off_tile, from_spawn = self.ground.left_tile(qpos, tile, fell)  # a truncation, respawned on its tile
        truncated = ((step_count >= cfg.episode_length) | off_tile) & ~fell
        done = (fell | truncated).astype(jnp.float32)

        rng, k_noise, k_cmd, k_reset = jax.random.split(info["rng"], 4)
        cmd = info["command"]
        resample = (step_count % cfg.commands.resample_steps == 0) & (info["fixed_command"] == 0)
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

        if cfg.sim.remat_substeps:
            substep = jax.checkpoint(substep)
        carry = (data, info["ctrl"], info["tau_meas"])
        (data, ctrl, tau_meas), _ = jax.lax.scan(substep, carry, None, cfg.sim.n_substeps,
                                                 unroll=int(cfg.sim.scan_unroll))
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
        step = {  # the quantities the terms' arguments name (rewards.py), once per step
            "v_xy": v_body[:2], "cmd_xy": cmd[:2], "w_z": w_body[2], "cmd_w_z": cmd[2],
            "sigma": cfg.reward.tracking_sigma, "v_z": v_body[2], "w_xy": w_body[:2], "gravity_xy": gravity[:2],
            "qdd": (qd - info["last_qd"]) / self.dt, "tau": tau, "qd": qd,
            "h": self.base_height(qpos) if height is None else height, "h_des": cfg.base_height_target,
            "foot_z": foot_z, "foot_v_xy": foot_v, "clearance_target": cfg.foot_clearance_target,
            "a": raw, "a_prev": info["last_act"], "a_prev2": info["last_last_act"],
            "air_time": air_time, "first_contact": first_contact,
            "knee_contact": a1_model.knee_contact(data, ids=self.ids),
            "q": qpos[7:19], "lower": self._soft_limits[0], "upper": self._soft_limits[1],
        }
        return rewards.terms(cfg.reward, step)

    def termination_rules(self) -> tuple[str, ...]:
        """Names of the active fall rules (termination.rule_names)."""
        return termination_lib.rule_names(self.config)

    def termination(self, data, height=None) -> dict:
        """Each active fall rule -> bool [] (termination.rules); height: base_height(data.qpos) if
        already computed."""
        return termination_lib.rules(self.config, self.ground, self.ids, data, SCAN_X, SCAN_Y, height)

    def auto_reset(self, model, out: State, info: dict, k_reset, from_spawn) -> State:
        """Where out.done: a fresh episode (same disturbance, command mode and tile, or the
        curriculum's next level); the finished transition's reward, done and flags are kept."""
        cfg = self.config
        keep, tile = info, info["tile"]
        if cfg.terrain.curriculum:  # the next episode's level, from this one's walk (legged_gym)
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

