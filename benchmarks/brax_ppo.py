"""Yardstick: brax's own `ppo.train` on the same env, physics and batch as `python -m train`.

    python -m benchmarks.brax_ppo --num-envs 4096 --steps 30000000 --out benchmarks/out/brax_ppo.json

The env is the trainer's (rl2ac_a1 with the PD law, Table II randomization per env slot,
`--physics legged_gym`: 5 ms x 4 substeps, 5 Newton iterations) and the batch is the trainer's:
num_envs x unroll_length env steps per iteration, num_minibatches minibatches, num_epochs passes
(brax: batch_size = num_envs / num_minibatches, num_updates_per_batch = num_epochs). brax's
networks are its MLPs on the observation history (actor) and history + privileged (critic),
512-256-128, tanh-squashed actions; ours add the CENet. Reported from brax's own progress
metrics: env steps/s (`training/sps`, the best of its reports) and the episode reward against
env steps; `python -m benchmarks.train` gives ours at the same batch and physics, on the same card.

Two work-arounds, as brax 0.14.2 needs on new jax: `jax.device_put_replicated` (removed) is
provided, and the law's Params are carried as plain leaves (they validate on unflatten, which
breaks on brax's [devices, N] leaves). Prints and writes JSON. Not a test.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import tyro

if not hasattr(jax, "device_put_replicated"):  # removed from jax; brax 0.14.2's ppo.train calls it
    def _replicated(x, devices):
        return jax.device_put(jax.tree.map(lambda a: jnp.stack([jnp.asarray(a)] * len(devices)), x), devices[0])
    jax.device_put_replicated = _replicated

from brax.training.agents.ppo import networks as ppo_networks  # noqa: E402
from brax.training.agents.ppo import train as ppo  # noqa: E402

from benchmarks._common import device_info, write_json  # noqa: E402
from envs.a1 import env as env_lib  # noqa: E402
from train.config import TRAIN_PHYSICS, PPOConfig  # noqa: E402
from train.environment import EpisodeStatsWrapper  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Args:
    num_envs: int = 4096
    steps: int = 30_000_000  # env steps of brax's run
    unroll_length: int = PPOConfig.unroll_length
    num_minibatches: int = PPOConfig.num_minibatches
    num_epochs: int = PPOConfig.num_epochs
    physics: str = "legged_gym"
    logs: int = 10  # progress reports over the run
    seed: int = 0
    out: str = "benchmarks/out/brax_ppo.json"


class BraxObs:
    """The env as brax's PPO sees it: obs {"state": history [225], "privileged_state": history +
    privileged}, the law's Params as plain leaves in info (see the module docstring)."""

    def __init__(self, env):
        self.env = env
        self.action_size = 12
        size = env.observation_size
        self.observation_size = {"state": (size["history"],),
                                 "privileged_state": (size["history"] + size["privileged"],)}
        self._treedef = None

    def __getattr__(self, name):
        return getattr(self.env, name)

    def _out(self, s):
        o = s.obs
        obs = {"state": o["history"], "privileged_state": jnp.concatenate([o["history"], o["privileged"]], -1)}
        leaves, self._treedef = jax.tree_util.tree_flatten(s.info["ctrl_params"])
        return s.replace(obs=obs, info=dict(s.info, raw_obs=o, ctrl_params=tuple(leaves)))

    def reset(self, rng):
        return self._out(self.env.reset(rng))

    def step(self, state, action):
        info = dict(state.info)
        raw = info.pop("raw_obs")
        info["ctrl_params"] = jax.tree_util.tree_unflatten(self._treedef, list(info["ctrl_params"]))
        return self._out(self.env.step(state.replace(obs=raw, info=info), action))


def main(args: Args) -> dict:
    base = env_lib.A1Env(law="pd", **TRAIN_PHYSICS[args.physics])
    devices = jax.local_device_count()
    env = BraxObs(EpisodeStatsWrapper(env_lib.training_env(base, args.num_envs // devices, jax.random.PRNGKey(args.seed))))
    t0, log = time.perf_counter(), []

    def progress(step, metrics):
        row = {"env_steps": int(step), "s": round(time.perf_counter() - t0, 2)}
        for k, v in metrics.items():
            if k in ("training/sps", "training/walltime") or k.endswith(("sum_reward", "/length", "/fall")):
                row[k] = round(float(v), 4)
        print(row, flush=True)
        log.append(row)

    factory = functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(512, 256, 128),
                                value_hidden_layer_sizes=(512, 256, 128), policy_obs_key="state",
                                value_obs_key="privileged_state")
    steps_per_iteration = args.num_envs * args.unroll_length
    ppo.train(environment=env, wrap_env=False, num_timesteps=args.steps, num_envs=args.num_envs,
              episode_length=1000, learning_rate=PPOConfig.learning_rate, entropy_cost=PPOConfig.entropy_coef,
              discounting=PPOConfig.discount, gae_lambda=PPOConfig.gae_lambda, unroll_length=args.unroll_length,
              batch_size=args.num_envs // args.num_minibatches, num_minibatches=args.num_minibatches,
              num_updates_per_batch=args.num_epochs, normalize_observations=True, reward_scaling=1.0,
              clipping_epsilon=PPOConfig.clip_epsilon, max_grad_norm=PPOConfig.max_grad_norm,
              num_evals=args.logs, run_evals=False, num_eval_envs=args.num_envs // devices, log_training_metrics=True,
              training_metrics_steps=max(args.steps // args.logs, steps_per_iteration),
              network_factory=factory, progress_fn=progress, seed=args.seed, use_pmap_on_reset=False)
    sps = [r["training/sps"] for r in log if "training/sps" in r]
    payload = {"benchmark": "brax_ppo", "args": dataclasses.asdict(args), "device": device_info(),
               "physics": TRAIN_PHYSICS[args.physics], "env_steps_per_iteration": steps_per_iteration,
               "env_steps_per_s": max(sps) if sps else None, "wall_s": round(time.perf_counter() - t0, 1),
               "log": log}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
