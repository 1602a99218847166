"""The A1 env's settings: `EnvConfig` (legged_gym's A1 and the paper's defaults), its validation,
and `apply_overrides` (the `--env-kwargs field value` of the command lines)."""

from __future__ import annotations

import dataclasses

from envs.a1 import constants as c
from envs.a1 import terrain as terrain_lib
from envs.a1.rewards import RewardConfig
from rl2ac_jax import controller as ctrl_lib
from rl2ac_jax import laws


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
    # mjx.Data per substep and recompute the step's internals (eval/tune/); no effect forward.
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


def apply_overrides(config: EnvConfig, overrides: dict) -> EnvConfig:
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
