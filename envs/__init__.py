"""Environments: the Unitree A1 on MuJoCo MJX. Importing this registers "rl2ac_a1" with brax."""

from brax import envs as _brax_envs

from envs.a1.env import A1Env, EnvConfig, VmapEnv, training_env  # noqa: F401

_brax_envs.register_environment("rl2ac_a1", A1Env)
