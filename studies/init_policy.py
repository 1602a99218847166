"""Benchmark: the reward the trainer's own freshly initialised policy sees.

    python -m studies.init_policy --out benchmarks/results/init_policy_cpu.json

studies/reward_at_init.py assumes a fresh policy acts as q_default + std * N(0, 1). The
trainer's behaviour policy (train/rollout.py) adds two things: the actor's mean is a random
function of the normalised o_t, and, with `ppo.sample_latent`, of the CENet latent z = μ + σ ε,
whose σ starts near 1, so that mean jumps from step to step like extra noise. This rolls that
policy (`loop.fresh_start`, the real networks, normaliser and latent sampling) on Table
II-randomized robots with random commands, for each (init_std, init_output_scale,
sample_latent), and reports the clipped reward per second, the share of steps whose unclipped
total is > 0 (the steps that carry a signal under only_positive clipping), the rms of the mean
action and of its step-to-step change. CPU is enough.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from studies.reward_at_init import env_overrides
from envs.a1.env import A1Env, training_env
from rl2ac_jax.networks import ActorCriticConfig
from train import loop, rollout
from train.config import PPOConfig, TrainConfig


@dataclasses.dataclass(frozen=True)
class Args:
    init_stds: tuple[float, ...] = (0.5, 1.0)
    output_scales: tuple[float, ...] = (1.0, 0.01)  # ActorCriticConfig.init_output_scale
    sample_latent: tuple[bool, ...] = (True,)  # PPOConfig.sample_latent
    num_robots: int = 16
    steps: int = 150  # policy steps (3 s)
    seed: int = 0
    env: tuple[str, ...] = ()  # more env settings, key=value (as reward_at_init's --env)
    out: str = "benchmarks/out/init_policy.json"


def run(args: Args, env: A1Env, init_std: float, scale: float, sample: bool) -> dict:
    n, dt = args.num_robots, env.dt
    config = TrainConfig(num_envs=n, seed=args.seed,
                         networks=ActorCriticConfig(init_std=init_std, init_output_scale=scale),
                         ppo=PPOConfig(sample_latent=sample))
    trainer = loop.make_trainer(config, env)
    state = loop.fresh_start(trainer).state
    policy = rollout.make_behaviour_policy(trainer.networks, state.params, state.normalizer, config.ppo)
    venv = training_env(env, n, jax.random.PRNGKey(args.seed))

    @jax.jit
    def roll(s, key):
        def body(s, k):
            a, extras = policy(s.obs, k)
            s = venv.step(s, a)
            raw = sum(v for name, v in s.metrics.items() if name.startswith("reward/"))
            return s, (s.reward, raw, extras["loc"], s.metrics["fall"])

        return jax.lax.scan(body, s, jax.random.split(key, args.steps))[1]

    start = jax.jit(venv.reset)(jax.random.split(jax.random.PRNGKey(args.seed + 1), n))
    clipped, raw, loc, fall = map(np.asarray, roll(start, jax.random.PRNGKey(args.seed + 2)))
    return {"init_std": init_std, "init_output_scale": scale, "sample_latent": sample,
            "clipped_reward_per_s": float(clipped.mean() / dt),
            "raw_reward_per_s": float(raw.mean() / dt),
            "share_of_steps_raw_positive": float(np.mean(raw > 0)),
            "mean_action_rms": float(np.sqrt(np.mean(loc ** 2))),
            "mean_action_step_change_rms": float(np.sqrt(np.mean(np.diff(loc, axis=0) ** 2))),
            "falls_per_robot_s": float(fall.sum() / (n * args.steps * dt))}


def main(args: Args) -> dict:
    env = A1Env(**env_overrides(args.env))
    rows = []
    for std in args.init_stds:
        for scale in args.output_scales:
            for sample in args.sample_latent:
                rows.append(run(args, env, std, scale, sample))
                print({k: round(v, 3) if isinstance(v, float) else v for k, v in rows[-1].items()},
                      flush=True)
    payload = {"benchmark": "init_policy", "device": device_info(), "args": dataclasses.asdict(args),
               "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
