"""Benchmark: the reward a freshly initialised policy sees, by its action noise.

    python -m studies.reward_at_init --kp 30 20 --stds 0 0.25 0.5 1 --out benchmarks/out/reward_at_init.json

A PPO policy starts with a mean near 0 and its initial action std (ActorCriticConfig.init_std,
1.0 as legged_gym's). This runs that start: actions std * N(0, 1), Table II-randomized robots,
random commands, auto-reset, for each Kp (Kd = Kp / 40) and std. With legged_gym's
only_positive_rewards the per-step total is clipped at 0: where the penalties that the noise
itself causes (action rate and smoothness, base angular velocity, joint accelerations) outweigh
the tracking terms on most steps, the clipped reward is ~0 whatever the policy does, and PPO has
no signal. Reports per setting: clipped and unclipped reward per second, the share of steps
whose unclipped total is > 0, falls per robot-second, and every term per second. CPU is enough.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1.env import A1Env, training_env


@dataclasses.dataclass(frozen=True)
class Args:
    kp: tuple[float, ...] = (30.0, 20.0)
    stds: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0)
    num_robots: int = 16
    steps: int = 150  # policy steps (3 s)
    seed: int = 0
    # More env settings as key=value in the flat names of envs/a1/config.py FLAT_NAMES:
    # --env solver_iterations=1 command_x=-0.5,1
    env: tuple[str, ...] = ()
    out: str = "benchmarks/out/reward_at_init.json"


def env_overrides(pairs: tuple[str, ...]) -> dict:
    """{'solver_iterations': 3, 'command_x': '-1,1'} from ('solver_iterations=3', 'command_x=-1,1')."""
    out = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise SystemExit(f"--env takes key=value pairs, got {pair!r}")
        for cast in (int, float):
            try:
                out[key] = cast(text)
                break
            except ValueError:
                continue
        else:
            out[key] = {"true": True, "false": False}.get(text.lower(), text)
    return out


def run_kp(kp: float, args: Args) -> list[dict]:
    env = A1Env(kp=kp, kd=kp / 40.0, **env_overrides(args.env))
    n, dt = args.num_robots, env.dt
    venv = training_env(env, n, jax.random.PRNGKey(args.seed))
    reset = jax.jit(venv.reset)

    @jax.jit
    def roll(state, key, std):
        def body(s, k):
            s = venv.step(s, std * jax.random.normal(k, (n, env.action_size)))
            terms = {name[len("reward/"):]: v for name, v in s.metrics.items() if name.startswith("reward/")}
            return s, (s.reward, sum(terms.values()), s.metrics["fall"], terms)

        return jax.lax.scan(body, state, jax.random.split(key, args.steps))[1]

    rows = []
    for std in args.stds:
        state = reset(jax.random.split(jax.random.PRNGKey(args.seed + 1), n))
        clipped, raw, fall, terms = jax.tree_util.tree_map(np.asarray, roll(state, jax.random.PRNGKey(args.seed + 2), std))
        rows.append({"kp": kp, "kd": kp / 40.0, "std": std,
                     "clipped_reward_per_s": float(clipped.mean() / dt), "raw_reward_per_s": float(raw.mean() / dt),
                     "share_of_steps_raw_positive": float(np.mean(raw > 0)),
                     "falls_per_robot_s": float(fall.sum() / (n * args.steps * dt)),
                     "terms_per_s": {k: float(v.mean() / dt) for k, v in terms.items()}})
    return rows


def main(args: Args) -> dict:
    rows = [r for kp in args.kp for r in run_kp(kp, args)]
    payload = {"benchmark": "reward_at_init", "device": device_info(), "args": dataclasses.asdict(args), "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
