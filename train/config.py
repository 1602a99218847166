"""Training configuration: frozen dataclasses, validated at construction, read by tyro.

Defaults: the paper (Sec. VI: Adam, lr 1e-3) and, where it defers to DreamWaQ [6], the
legged_gym/rsl_rl PPO settings for the A1.
"""

from __future__ import annotations

import dataclasses
from typing import Literal, Optional, Union

from envs.a1 import config as env_config_lib
from envs.a1.config import EnvConfig
from rl2ac_jax.cenet import CENetConfig
from rl2ac_jax.networks import ActorCriticConfig

EnvKwargValue = Union[bool, int, float, str]


class ConfigError(ValueError):
    """A configuration the run cannot use (also: the env breaks the observation contract)."""


def _check_positive(owner: str, **sizes: int) -> None:
    for name, value in sizes.items():
        if not value > 0:
            raise ConfigError(f"{owner}.{name} must be positive, got {value!r}")


def _check_range(owner: str, name: str, value: float, low: float, high: float, *,
                 low_open: bool = False) -> None:
    ok = (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ConfigError(f"{owner}.{name} must be in {bracket}{low}, {high}], got {value!r}")


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO + CENet optimisation (rsl_rl/legged_gym defaults for the A1, lr from the paper)."""

    learning_rate: float = 1e-3  # Adam step size (paper Sec. VI); the adaptive schedule's start
    lr_schedule: Literal["adaptive", "fixed"] = "adaptive"  # rsl_rl: lr follows the KL
    desired_kl: float = 0.01  # target of the adaptive schedule
    clip_epsilon: float = 0.2  # ratio clip of the surrogate (and of the value loss)
    discount: float = 0.99  # γ
    gae_lambda: float = 0.95  # λ of GAE
    entropy_coef: float = 0.01
    value_loss_coef: float = 1.0
    clip_value_loss: bool = True  # rsl_rl's clipped value loss
    cenet_loss_coef: float = 1.0  # weight of L_CE (Eq. 6) in the joint loss
    num_epochs: int = 5  # passes over each rollout
    # per epoch: 16 at the default 16384 envs x 24 is rsl_rl's minibatch of 24,576 steps (4 at 4096 envs)
    num_minibatches: int = 16
    unroll_length: int = 24  # policy steps per env per iteration
    max_grad_norm: float = 1.0  # global-norm gradient clip
    normalize_advantage: bool = True  # over the whole rollout
    normalize_observations: bool = True  # running mean/std of the network inputs
    obs_clip: float = 10.0  # clip of the normalised inputs
    sample_latent: bool = True  # actor sees z = μ + σ·ε in training (DreamWaQ); μ when deployed
    oracle_velocity: bool = False  # ablation: actor sees the true body velocity, not v̂ (legged_gym)
    # compute dtype of the networks' layers in training: "bfloat16" is mixed precision (parameters,
    # optimizer, losses and the physics stay float32); the shipped policy runs in float32 either way
    network_dtype: Literal["float32", "bfloat16"] = "bfloat16"

    def __post_init__(self):
        _check_positive(
            "ppo",
            num_epochs=self.num_epochs,
            num_minibatches=self.num_minibatches,
            unroll_length=self.unroll_length,
        )
        for name in ("learning_rate", "desired_kl", "clip_epsilon", "max_grad_norm", "obs_clip"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"ppo.{name} must be positive, got {getattr(self, name)!r}")
        for name in ("entropy_coef", "value_loss_coef", "cenet_loss_coef"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"ppo.{name} must be >= 0, got {getattr(self, name)!r}")
        _check_range("ppo", "discount", self.discount, 0.0, 1.0, low_open=True)
        _check_range("ppo", "gae_lambda", self.gae_lambda, 0.0, 1.0)
        if self.network_dtype not in ("float32", "bfloat16"):
            raise ConfigError(
                f"ppo.network_dtype must be 'float32' or 'bfloat16', got {self.network_dtype!r}"
            )
        if self.lr_schedule not in ("adaptive", "fixed"):
            raise ConfigError(
                f"ppo.lr_schedule must be 'adaptive' or 'fixed', got {self.lr_schedule!r}"
            )


# Physics presets of the project's A1 env (env_name "rl2ac_a1") for training, merged under
# env_kwargs (which win). "legged_gym": legged_gym's A1 sim (dt 5 ms, decimation 4: PD at 200 Hz)
# with a contact solve of 4 Newton and 3 line-search iterations (within 0.008 m/s of 5 and 5 at
# 5 ms, docs/studies/training.md; 1.14x the env steps/s; a 576M policy trained so meets the five
# walking criteria at the sweeps' 1 ms x 20 as the shipped one, trained at 5 and 5, does). "env":
# the env's own defaults (1 ms x 20 substeps, 3 iterations), 5x the physics work per policy step.
TRAIN_PHYSICS = {
    "legged_gym": {"sim_dt": 0.005, "n_substeps": 4, "solver_iterations": 4, "ls_iterations": 3},
    "env": {},
}
A1_ENV_NAME = "rl2ac_a1"
# The trainer's rl2ac_a1 env: EnvConfig with the "legged_gym" physics as its sim group.
TRAIN_ENV = env_config_lib.replace(EnvConfig(), **TRAIN_PHYSICS["legged_gym"])

COMMANDS_FILE = "commands.log"  # <output_dir>/: one line per run of a --resume chain (train.ship)

@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run of the RL2AC policy (`python -m train`)."""

    env_name: str = "rl2ac_a1"  # a brax-registered env (`import envs` registers rl2ac_a1)
    terrain: str = "flat"  # the ground's kind, as --env.terrain.kind (unless "flat")
    # The rl2ac_a1 env's settings (envs/a1/config.py), one flag per field: --env.law, --env.sim.dt,
    # --env.reward.tracking-sigma, --env.terrain.curriculum, --env.commands.stairs-x 0.3 1, ...
    # Its sim group defaults to legged_gym's physics (TRAIN_PHYSICS, 5 ms x 4 substeps).
    env: EnvConfig = TRAIN_ENV
    # Keyword arguments of another registered env. For rl2ac_a1 the settings' flat names
    # (envs/a1/config.py FLAT_NAMES, e.g. sim_dt 0.005) still work, deprecated: use --env.*.
    env_kwargs: dict[str, EnvKwargValue] = dataclasses.field(default_factory=dict)
    # The sim group's preset: "legged_gym" (--env.sim's defaults) or "env" (the env's own 1 ms x 20
    # substeps, 3 iterations; not together with --env.sim.* flags).
    physics: Literal["legged_gym", "env"] = "legged_gym"
    wrapper: Literal["auto", "brax", "env"] = "auto"  # batching: train/environment.py
    episode_length: int = 1000  # policy steps (20 s at 50 Hz, legged_gym)
    # robots simulated in parallel: on one H100 16384 runs 1.67x the env steps/s of 4096 and learns
    # as well per env step from 100M on (docs/performance.md); a CPU run wants far fewer (--num-envs 256)
    num_envs: int = 16384
    num_timesteps: int = 576_000_000  # env steps: the paper's 8000 iterations x 3000 envs x 24
    seed: int = 0
    output_dir: str = "runs/rl2ac_a1"  # checkpoints/, tensorboard/ and config.json go here
    checkpoint_interval: int = 100  # iterations between checkpoints (and one at the end)
    keep_checkpoints: int = 5  # newest checkpoints kept on disk
    # Env steps at which the policy part is also kept, apart from the rotating checkpoints:
    # <output_dir>/snapshots/<env steps, 10 digits>/ (the first iteration at or past each; the
    # training-scale study reads them). E.g. --snapshot-steps 25000000 50000000 100000000
    snapshot_steps: tuple[int, ...] = ()
    log_interval: int = 10  # iterations between TensorBoard writes
    eval_interval: int = 50  # iterations between deterministic evaluations (walk/*); 0: none
    # Keep the policy of the first walk check that meets the nominal walking criteria (eval.walk
    # CRITERIA at 0.5 and 0.2 m/s and 0.5 rad/s) as <output_dir>/first_walk/, once per run folder:
    # `python -m eval.walk --checkpoint <output_dir>/first_walk` then gives all five criteria.
    snapshot_first_walk: bool = False
    num_eval_envs: int = 128
    resume: bool = False  # continue from the newest checkpoint in output_dir
    # Warm start: the newest checkpoint under this run folder (or checkpoint) gives the initial
    # parameters, normaliser, Adam state and action std; iterations and env steps count from 0
    # (e.g. a rough-terrain run from the flat policy). Same networks required.
    init_from: str = ""
    # Stop after the iteration that passes this many seconds of this run's wall time (from the
    # start of training: compile, evals and checkpoint writes included), writing a checkpoint
    # (0: no limit). For chained runs under a per-command limit: `--time-limit-s 540`.
    time_limit_s: float = 0.0
    # A smaller batch first (0: none): warmup_envs envs until warmup_steps env steps, then num_envs.
    # Early learning is bound by iterations, not env steps (8192 envs walked after 19.7M steps,
    # 16384 after about 31M), but one run with --warmup-envs 8192 --warmup-steps 40000000 walked
    # at 31.5M, no sooner (docs/studies/throughput.md); the num_envs reset and iteration compile in
    # the background meanwhile. warmup_minibatches 0: the count that keeps the num_envs phase's
    # minibatch size.
    warmup_envs: int = 0
    warmup_steps: int = 0
    warmup_minibatches: int = 0
    ppo: PPOConfig = PPOConfig()  # PPO's settings (paper Sec. VI, rsl_rl's for the A1)
    cenet: CENetConfig = CENetConfig()  # the CENet encoder (rl2ac_jax/cenet.py)
    networks: ActorCriticConfig = ActorCriticConfig()  # the actor and the critic (rl2ac_jax/networks.py)

    def __post_init__(self):
        _check_positive(
            "config",
            episode_length=self.episode_length,
            num_envs=self.num_envs,
            num_timesteps=self.num_timesteps,
            checkpoint_interval=self.checkpoint_interval,
            keep_checkpoints=self.keep_checkpoints,
            log_interval=self.log_interval,
            num_eval_envs=self.num_eval_envs,
        )
        if any(not s > 0 for s in self.snapshot_steps):
            raise ConfigError(f"config.snapshot_steps must be positive env steps, got {self.snapshot_steps!r}")
        if self.time_limit_s < 0:
            raise ConfigError(f"config.time_limit_s must be >= 0, got {self.time_limit_s!r}")
        if self.eval_interval < 0:
            raise ConfigError(f"config.eval_interval must be >= 0, got {self.eval_interval!r}")
        if self.snapshot_first_walk and not self.eval_interval:
            raise ConfigError("config.snapshot_first_walk needs walk checks: pass --eval-interval N (e.g. 10)")
        if self.wrapper not in ("auto", "brax", "env"):
            raise ConfigError(
                f"config.wrapper must be 'auto', 'brax' or 'env', got {self.wrapper!r}"
            )
        if not self.env_name:
            raise ConfigError("config.env_name must not be empty")
        if self.physics not in TRAIN_PHYSICS:
            raise ConfigError(f"config.physics must be one of {', '.join(TRAIN_PHYSICS)}, got {self.physics!r}")
        if self.env_name == A1_ENV_NAME:
            self.env_config()  # a conflict of the shorthands with --env.* fails here, in one line
        elif self.env != TRAIN_ENV:
            raise ConfigError(f"config.env (--env.*) sets the rl2ac_a1 env; {self.env_name!r} takes --env-kwargs")
        if not self.output_dir:
            raise ConfigError("config.output_dir must not be empty")
        if self.init_from and self.resume:
            raise ConfigError("config.init_from and config.resume exclude each other: --resume "
                              "continues output_dir's own run, --init-from starts a new one")
        self._check_warmup()
        batch = self.num_envs * self.ppo.unroll_length
        if batch % self.ppo.num_minibatches:
            raise ConfigError(
                f"config.num_envs * ppo.unroll_length ({batch}) must be divisible by "
                f"ppo.num_minibatches ({self.ppo.num_minibatches})"
            )

    def _check_warmup(self) -> None:
        if min(self.warmup_envs, self.warmup_steps, self.warmup_minibatches) < 0:
            raise ConfigError("config.warmup_envs, warmup_steps and warmup_minibatches must be >= 0, got "
                              f"{self.warmup_envs!r}, {self.warmup_steps!r}, {self.warmup_minibatches!r}")
        if not self.warmup_envs:
            if self.warmup_steps or self.warmup_minibatches:
                raise ConfigError("config.warmup_steps and warmup_minibatches need warmup_envs: "
                                  "pass --warmup-envs N (e.g. 8192) or drop them")
            return
        if not self.warmup_steps:
            raise ConfigError("config.warmup_envs needs warmup_steps, the env steps before num_envs "
                              "takes over: e.g. --warmup-steps 40000000")
        if self.env_name == A1_ENV_NAME and self.env_config().terrain.curriculum:
            raise ConfigError("config.warmup_envs does not combine with a terrain curriculum (each robot's "
                              "tile is kept per env): drop --warmup-envs or --env.terrain.curriculum")
        batch, minibatches = self.warmup_envs * self.ppo.unroll_length, self.warmup_minibatches_or_kept()
        if batch % minibatches:
            raise ConfigError(
                f"config.warmup_envs * ppo.unroll_length ({batch}) must be divisible by the warmup's "
                f"{minibatches} minibatches: pass --warmup-minibatches")

    def warmup_minibatches_or_kept(self) -> int:
        """The warmup's minibatch count: warmup_minibatches, or the one that keeps the minibatch
        size of the num_envs phase (at least 1)."""
        if self.warmup_minibatches:
            return self.warmup_minibatches
        return max(1, round(self.ppo.num_minibatches * self.warmup_envs / self.num_envs))

    def warmup_config(self) -> Optional["TrainConfig"]:
        """The warmup phase as a run of its own (None without one): warmup_envs envs and their
        minibatches, ending at warmup_steps (or at num_timesteps, if that comes first)."""
        if not self.warmup_envs:
            return None
        return dataclasses.replace(
            self, num_envs=self.warmup_envs, num_timesteps=min(self.warmup_steps, self.num_timesteps),
            ppo=dataclasses.replace(self.ppo, num_minibatches=self.warmup_minibatches_or_kept()),
            warmup_envs=0, warmup_steps=0, warmup_minibatches=0)

    def env_config(self) -> EnvConfig:
        """The rl2ac_a1 env's settings: `env`, with the physics and terrain shorthands and the
        deprecated flat env_kwargs on top."""
        config = self.env
        if self.physics == "env":
            if config.sim != TRAIN_ENV.sim:
                raise ConfigError("config.physics='env' sets env.sim to the env's own (1 ms x 20); "
                                  "pass either --physics env or --env.sim.* flags")
            config = dataclasses.replace(config, sim=EnvConfig().sim)
        if self.terrain != "flat":
            if config.terrain.kind not in ("flat", self.terrain):
                raise ConfigError(f"config.terrain={self.terrain!r} and env.terrain.kind={config.terrain.kind!r} "
                                  "differ: pass one of --terrain and --env.terrain.kind")
            config = env_config_lib.replace(config, terrain=dict(kind=self.terrain))
        try:
            return env_config_lib.replace(config, **self.env_kwargs) if self.env_kwargs else config.check()
        except ValueError as e:
            raise ConfigError(f"env {self.env_name!r}: {e}") from None

    def env_arguments(self) -> dict:
        """The registered env's keyword arguments: rl2ac_a1's config=env_config(); another env's
        env_kwargs (and terrain= unless "flat")."""
        if self.env_name == A1_ENV_NAME:
            return {"config": self.env_config()}
        return {**self.env_kwargs, **({"terrain": self.terrain} if self.terrain != "flat" else {})}

    @property
    def steps_per_iteration(self) -> int:
        """Env steps collected per iteration: num_envs x unroll_length."""
        return self.num_envs * self.ppo.unroll_length

    @property
    def num_iterations(self) -> int:
        """Iterations that reach num_timesteps (rounded up)."""
        return -(-self.num_timesteps // self.steps_per_iteration)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)
