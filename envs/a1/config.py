"""The A1 env's settings: `EnvConfig`, nested frozen groups (legged_gym's A1 and the paper's
defaults), their validation, and `replace` (the keyword form that A1Env and brax's registry take).

    EnvConfig(law, kp, kd, variant, episode_length, ...)      the robot, its 1 kHz law, resets
      .sim          SimConfig          the physics step, the 1 kHz substeps, the contact solve
      .commands     CommandConfig      the velocity commands (envs/a1/commands.py)
      .termination  TerminationConfig  the fall rules (envs/a1/termination.py)
      .terrain      TerrainConfig      the ground (envs/a1/ground.py, terrain.py)
      .reward       RewardConfig       Table I's weights (envs/a1/rewards.py)

On the command line the groups are flags: `python -m train --env.reward.tracking-sigma 0.1
--env.sim.solver-iterations 10 --env.terrain.kind mixed_stairs`. In Python:
`A1Env(law="rl2ac", sim=dict(dt=0.005, n_substeps=4))` (a dict changes some of a group's
fields, a group object replaces it). The flat names of the settings before they were grouped
(`sim_dt`, `command_x`, `reward_tracking_sigma`, ...: `FLAT_NAMES`) still work as keywords: they
are how brax's `get_environment("rl2ac_a1", sim_dt=...)` and older run folders' config.json
spell them.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

from envs.a1 import constants as c
from envs.a1 import terrain as terrain_lib
from envs.a1.rewards import RewardConfig
from rl2ac_jax import controller as ctrl_lib
from rl2ac_jax import laws


COMMAND_MODES = ("auto", "yaw_rate", "heading")
HEADING_GAIN = 0.5  # legged_gym: yaw-rate command = 0.5 wrap(heading - yaw), then clipped


def _bad(group: str, config, field: str, rule: str):
    raise ValueError(f"EnvConfig.{group}{field}={getattr(config, field)!r}: {rule}")


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """The physics: MJX's step, the substeps per policy step, the contact solve."""

    # Physics (and 1 kHz law) step, s: the paper's 1 ms. legged_gym trains its A1 at 5 ms with 4
    # substeps (200 Hz PD), the trainer's default (train/config.py TRAIN_PHYSICS): 4x the policy
    # steps/s (5 ms steps need 5 Newton iterations to converge in a gait, benchmarks/RESULTS.md).
    # The sweeps and RL2AC run at 1 ms.
    dt: float = c.SIM_DT
    n_substeps: int = c.N_SUBSTEPS  # 1 kHz substeps per 50 Hz policy step
    # Contact solver: Newton, 3 iterations / 5 line-search steps (the XML's). With impratio 100, one
    # iteration is not converged in a gait: a scripted trot in MJX then walks at 0.07 m/s instead
    # of 0.19 and earns half its reward (in MuJoCo C it walks the wrong way round); 3 iterations
    # match 10 within 0.01 m/s (studies/solver_convergence.py).
    solver_iterations: int = 3
    ls_iterations: int = 5
    # Friction-cone impedance ratio (the XML's 100, as Menagerie's A1: PD-standing feet hold). With
    # 1 the solve converges in one iteration in a gait, but standing feet creep ~3 cm in 5 s.
    impratio: float = 100.0
    knee_collision: bool = True  # the knee spheres collide with the floor (False: feet only)
    # jax.checkpoint each 1 kHz substep: reverse-mode gradients through a rollout store one
    # mjx.Data per substep and recompute the step's internals (eval/tune/); no effect forward.
    remat_substeps: bool = False
    # lax.scan's unroll of the substep loop (1: a loop; n_substeps: straight-line code, which XLA
    # may fuse across substeps, at a longer compile). The same arithmetic either way.
    scan_unroll: int = 1

    def __post_init__(self):
        for f in ("n_substeps", "solver_iterations", "ls_iterations", "scan_unroll"):
            if int(getattr(self, f)) <= 0:
                _bad("sim.", self, f, "must be a positive integer")
        for f in ("dt", "impratio"):
            if not getattr(self, f) > 0:
                _bad("sim.", self, f, "must be > 0")

    @property
    def policy_dt(self) -> float:
        """s per policy step: dt x n_substeps (0.02 s, 50 Hz)."""
        return self.dt * self.n_substeps


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    """The velocity commands (envs/a1/commands.py), sampled per episode."""

    # Ranges: legged_gym's +-1 on every axis. Narrower ranges (the paper's experiments walk forward
    # at 0.1-0.5 m/s) make standing still earn 57% of what perfect tracking earns, against 28% here
    # (studies/standing_reward.py): a trap for PPO.
    x: tuple[float, float] = (-1.0, 1.0)  # m/s
    y: tuple[float, float] = (-1.0, 1.0)  # m/s
    yaw: tuple[float, float] = (-1.0, 1.0)  # rad/s
    # On stairs tiles (the grid's "stairs*" columns) vx and vy come from these ranges instead; ()
    # means x / y. A blind policy trained on +-1 everywhere climbs backward (0.106 m steps: 81%
    # reach the top at -0.5 m/s, 6% at +0.5; benchmarks/RESULTS.md): a forward range there, e.g.
    # --env.commands.stairs-x 0.3 1 --env.commands.stairs-y -0.3 0.3, asks the climb the paper's
    # stairs experiment needs.
    stairs_x: tuple[float, ...] = ()  # m/s
    stairs_y: tuple[float, ...] = ()  # m/s
    resample_steps: int = 500  # resample mid-episode every 10 s (legged_gym)
    mode: str = "auto"  # "yaw_rate" | "heading" (legged_gym) | "auto": heading with the curriculum

    def __post_init__(self):
        if int(self.resample_steps) <= 0:
            _bad("commands.", self, "resample_steps", "must be a positive integer")
        if self.mode not in COMMAND_MODES:
            _bad("commands.", self, "mode", f"must be one of {COMMAND_MODES}")
        for f in ("x", "y", "yaw", "stairs_x", "stairs_y"):
            rng = getattr(self, f)
            if f.startswith("stairs") and len(rng) == 0:
                continue
            if len(rng) != 2 or rng[0] > rng[1]:
                _bad("commands.", self, f, "must be (low, high) with low <= high"
                     + (" or () for the plain range" if f.startswith("stairs") else ""))


@dataclasses.dataclass(frozen=True)
class TerminationConfig:
    """The fall rules (envs/a1/termination.py); a diverged state always ends an episode."""

    fall_height: float = 0.12  # m, trunk origin above the ground; 0: no height rule (the sweeps')
    knee_height: float = 0.0  # m, knee joint above the ground; 0: no knee rule (legged_gym)
    tilt_limit: float = 1.0  # rad from upright
    trunk_contact: bool = True  # a trunk-box corner within trunk_contact_height of the ground ends it
    trunk_contact_height: float = 0.005  # m

    def __post_init__(self):
        if not self.tilt_limit > 0:
            _bad("termination.", self, "tilt_limit", "must be > 0")
        for f in ("fall_height", "knee_height", "trunk_contact_height"):
            if getattr(self, f) < 0:
                _bad("termination.", self, f, "must be >= 0")


@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """The ground (envs/a1/ground.py): the plane, or a tile grid of envs/a1/terrain.py."""

    kind: str = "flat"  # "flat" | "rough" | "stairs" | "slope" | "mixed" | "mixed_stairs" | "fig22"
    levels: int = terrain_lib.LEVELS  # difficulty rows (legged_gym num_rows)
    tile_size: float = terrain_lib.TILE_SIZE  # m (legged_gym terrain_length)
    scale: float = terrain_lib.SCALE  # m per hfield cell
    seed: int = 0  # noise of the rough tiles
    curriculum: bool = False  # legged_gym terrain curriculum (needs a terrain other than flat)
    curriculum_init_level: int = 5  # first levels drawn from [0, this] (legged_gym max_init_terrain_level)

    def __post_init__(self):
        if self.kind != "flat" and self.kind not in terrain_lib.KINDS:
            _bad("terrain.", self, "kind", f"must be 'flat' or one of {tuple(terrain_lib.KINDS)}")
        if int(self.levels) <= 0:
            _bad("terrain.", self, "levels", "must be a positive integer")
        for f in ("tile_size", "scale"):
            if not getattr(self, f) > 0:
                _bad("terrain.", self, f, "must be > 0")
        cells = self.tile_size / self.scale
        if abs(cells - round(cells)) > 1e-6:
            _bad("terrain.", self, "scale", f"must divide terrain.tile_size={self.tile_size}")
        if self.curriculum_init_level < 0:
            _bad("terrain.", self, "curriculum_init_level", "must be >= 0")

    @property
    def has_stairs(self) -> bool:
        return self.kind != "flat" and any(t.startswith("stairs") for t in terrain_lib.KINDS[self.kind])


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Env settings; defaults are legged_gym's A1 and the paper's."""

    law: str = "pd"  # rl2ac_jax/laws.py: "pd" (Eq. 2, training), "rl2ac" (Eq. 9-15), "integral", "dob", ...
    kp: float = c.KP  # Nm/rad, PD stiffness (constants.py says why 30, not legged_gym's 20)
    kd: float = c.KD  # Nm s/rad; alpha = kp / kd = 40 as legged_gym's
    variant: str = "diagonal"  # rl2ac_jax.controller variant
    episode_length: int = 1000  # policy steps (20 s), legged_gym
    action_clip: float = 10.0
    randomize_actuator: bool = True  # Table II Kp / Kd / motor strength factors per episode
    obs_noise: float = 1.0  # legged_gym noise_level
    push_force_max: float = 0.0  # N, uniform per episode on x, y (d_t); 0: no pushes
    init_base_vel: float = 0.0  # m/s, rad/s: base twist uniform in +-this at reset (legged_gym 0.5)
    init_joint_noise: float = 0.1  # rad, uniform around the default pose at reset
    base_height_target: float = 0.30  # m, h^des of Table I (the A1 stands at about 0.30 m)
    foot_clearance_target: float = 0.08  # m, p^des_f,z of Table I
    measured_torque_includes_external: bool = False  # see envs/a1/actuator.py
    auto_reset: bool = True
    random_initial_step: bool = True  # legged_gym init_at_random_ep_len (only with auto_reset)
    sim: SimConfig = SimConfig()
    commands: CommandConfig = CommandConfig()
    termination: TerminationConfig = TerminationConfig()
    terrain: TerrainConfig = TerrainConfig()
    reward: RewardConfig = RewardConfig()  # weights and clipping (rewards.py)

    def __post_init__(self):
        def bad(field, rule):
            _bad("", self, field, rule)

        if self.law not in laws.NAMES:
            bad("law", f"must be one of {laws.NAMES}")
        if self.variant not in ctrl_lib.VARIANTS:
            bad("variant", f"must be one of {ctrl_lib.VARIANTS}")
        if int(self.episode_length) <= 0:
            bad("episode_length", "must be a positive integer")
        for f in ("action_clip", "kp", "kd"):
            if not getattr(self, f) > 0:
                bad(f, "must be > 0")
        for f in ("obs_noise", "push_force_max", "init_joint_noise", "init_base_vel"):
            if getattr(self, f) < 0:
                bad(f, "must be >= 0")

    def check(self) -> "EnvConfig":
        """The rules between fields that depend on the ground (A1Env checks them when it is built, so
        that command lines may set the ground and what depends on it in any order); returns self."""
        if self.terrain.curriculum and self.terrain.kind == "flat":
            raise ValueError("EnvConfig.terrain.curriculum=True: needs a terrain other than 'flat' (terrain.kind)")
        if (self.commands.stairs_x or self.commands.stairs_y) and not self.terrain.has_stairs:
            raise ValueError(f"EnvConfig.commands.{'stairs_x' if self.commands.stairs_x else 'stairs_y'}="
                             f"{self.commands.stairs_x or self.commands.stairs_y!r}: needs a terrain with stairs "
                             "columns (e.g. terrain.kind='mixed_stairs')")
        return self

    @property
    def heading_command(self) -> bool:
        """Whether the yaw-rate command follows a sampled heading (commands.py)."""
        return self.commands.mode == "heading" or (self.commands.mode == "auto" and self.terrain.curriculum)


GROUPS = {"sim": SimConfig, "commands": CommandConfig, "termination": TerminationConfig,
          "terrain": TerrainConfig, "reward": RewardConfig}

# The settings' flat names from before the groups: flat name -> (group, field).
FLAT_NAMES = {
    "sim_dt": ("sim", "dt"), "n_substeps": ("sim", "n_substeps"),
    "solver_iterations": ("sim", "solver_iterations"), "ls_iterations": ("sim", "ls_iterations"),
    "impratio": ("sim", "impratio"), "knee_collision": ("sim", "knee_collision"),
    "remat_substeps": ("sim", "remat_substeps"), "scan_unroll": ("sim", "scan_unroll"),
    "command_x": ("commands", "x"), "command_y": ("commands", "y"), "command_yaw": ("commands", "yaw"),
    "stairs_command_x": ("commands", "stairs_x"), "stairs_command_y": ("commands", "stairs_y"),
    "command_resample_steps": ("commands", "resample_steps"), "command_mode": ("commands", "mode"),
    "fall_height": ("termination", "fall_height"), "knee_height": ("termination", "knee_height"),
    "tilt_limit": ("termination", "tilt_limit"), "trunk_contact": ("termination", "trunk_contact"),
    "trunk_contact_height": ("termination", "trunk_contact_height"),
    "terrain_levels": ("terrain", "levels"), "terrain_tile_size": ("terrain", "tile_size"),
    "terrain_scale": ("terrain", "scale"), "terrain_seed": ("terrain", "seed"),
    "curriculum": ("terrain", "curriculum"), "curriculum_init_level": ("terrain", "curriculum_init_level"),
    **{f"reward_{f.name}": ("reward", f.name) for f in dataclasses.fields(RewardConfig)},
}
DEPRECATED = {"controller": "law"}  # old keyword -> its name now (accepted with a warning line)


def _range(name: str, value):
    """A range given as text ("-1,1" or "-1 1", from a command line or an old config.json) or a list."""
    if isinstance(value, str):
        try:
            return tuple(float(x) for x in value.replace(",", " ").split())
        except ValueError:
            raise ValueError(f"rl2ac_a1: {name}={value!r} must be numbers like '-1,1'") from None
    return tuple(value) if isinstance(value, list) else value


def _group(base, name: str, value):
    if isinstance(value, GROUPS[name]):
        return value
    if not isinstance(value, dict):
        raise ValueError(f"rl2ac_a1: {name}= takes a {GROUPS[name].__name__} or a dict of its fields, "
                         f"got {type(value).__name__}")
    known = {f.name: f for f in dataclasses.fields(GROUPS[name])}
    unknown = sorted(set(value) - set(known))
    if unknown:
        raise ValueError(f"rl2ac_a1: unknown field {name}.{unknown[0]}; valid: {sorted(known)}")
    value = {k: (_range(f"{name}.{k}", v) if isinstance(getattr(base, k), tuple) else v) for k, v in value.items()}
    return dataclasses.replace(base, **value)


def replace(config: EnvConfig, **changes: Any) -> EnvConfig:
    """`config` with `changes`: top-level fields (law="rl2ac"), groups (sim=dict(dt=0.005) changes
    those fields, sim=SimConfig(...) replaces the group), the flat names of FLAT_NAMES
    (sim_dt=0.005, reward_tracking_sigma=0.1), and "terrain" as a kind's name (terrain="rough").
    Checked field by field and between fields (EnvConfig.check)."""
    top = {f.name for f in dataclasses.fields(EnvConfig)}
    groups: dict[str, dict] = {}
    plain: dict[str, Any] = {}
    for key, value in changes.items():
        if key in DEPRECATED:
            print(f"rl2ac_a1: {key}= is deprecated; use {DEPRECATED[key]}=", file=sys.stderr)
            key = DEPRECATED[key]
        if key == "terrain" and isinstance(value, str):
            groups.setdefault("terrain", {})["kind"] = value
        elif key in GROUPS:
            if isinstance(value, GROUPS[key]):
                plain[key] = value
            else:
                groups.setdefault(key, {}).update(value if isinstance(value, dict) else {"": value})
        elif key in FLAT_NAMES:
            group, field = FLAT_NAMES[key]
            groups.setdefault(group, {})[field] = value
        elif key in top:
            plain[key] = value
        else:
            raise ValueError(f"rl2ac_a1: unknown config field {key!r}; valid: {sorted(top)}, "
                             f"a group's fields as {{group}}=dict(...), or the flat names {sorted(FLAT_NAMES)}")
    for name, fields in groups.items():
        if "" in fields:
            _group(None, name, fields[""])  # raises: neither a group nor a dict
        plain[name] = _group(plain.get(name, getattr(config, name)), name, fields)
    return dataclasses.replace(config, **plain).check()


def from_record(record: dict) -> EnvConfig:
    """The EnvConfig a run folder's config.json recorded as "env_config": nested (dataclasses.asdict
    of the groups) or in the flat names of runs from before the groups ("controller" read as law)."""
    record = {("law" if k == "controller" else k): v for k, v in record.items()}
    return replace(EnvConfig(), **record)


def default_config() -> EnvConfig:
    return EnvConfig()
