"""Benchmark: the robot-side numpy runtime on the CPU, per call, against the 1 kHz / 50 Hz budgets.

    python -m benchmarks.numpy_runtime --out benchmarks/results/numpy_runtime/numpy_runtime_cpu_2026-12-15.json
    python -m benchmarks.numpy_runtime --policy policy.npz        (an exported file; default random weights)

Times, one call at a time as a robot loop makes them (one robot, unbatched): the RL2AC step
(rl2ac_jax/numpy_runtime.py `RL2AC.step`, diagonal and full 12x12) against the 1 ms substep,
and the policy step (normalise, CENet encoder, actor mean) plus building o_t and pushing the
history, against the 20 ms policy step. Weights do not change the cost: without --policy the
networks have the shipped sizes (225-128-64-47, 64-512-256-128-12) and random weights. JAX is
never imported (checked at the end). Prints and writes JSON.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np
import tyro

from rl2ac_jax import numpy_runtime as rt

# The env's numbers the runtime needs beside the weights (eval/export.py env_settings writes them
# from envs/a1; repeated here because importing envs imports jax).
ENV = {"action_scale": 0.25, "action_clip": 10.0, "kp": 30.0, "kd": 0.75, "torque_limit": 33.5, "sim_dt": 0.001,
       "n_substeps": 20, "history": 5, "obs_scale_ang_vel": 0.25, "obs_scale_dof_vel": 0.05,
       "command_scale": [2.0, 2.0, 0.25]}


@dataclasses.dataclass(frozen=True)
class Args:
    policy: Optional[str] = None
    """An exported .npz (python -m eval.export); default random weights of the shipped sizes."""
    controller_calls: int = 20000
    policy_calls: int = 2000
    out: str = "benchmarks/out/numpy_runtime.json"


def random_policy(seed: int = 0) -> rt.Policy:
    rng = np.random.default_rng(seed)
    meta = {"format": rt.FORMAT, "version": rt.VERSION, "activation": "elu", "encoder_layers": [225, 128, 64, 47],
            "actor_layers": [64, 512, 256, 128, 12], "latent_size": 16, "velocity_size": 3, "q_size": 12,
            "obs_size": 45, "history_size": 225, "action_size": 12, "obs_clip": 10.0, "v_hat_scale": 2.0,
            "oracle_velocity": False, "env": ENV, "source": "random weights (benchmark)"}
    arrays = {rt.META_KEY: np.array(json.dumps(meta))}
    for net in ("encoder", "actor"):
        sizes = meta[f"{net}_layers"]
        for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            arrays[f"{net}.{i}.kernel"] = (rng.normal(0, 1, (n_in, n_out)) / np.sqrt(n_in)).astype(np.float32)
            arrays[f"{net}.{i}.bias"] = np.zeros(n_out, np.float32)
    for k, n in (("state", 45), ("history", 225)):
        arrays[f"obs_mean.{k}"] = rng.normal(0, 0.1, n).astype(np.float32)
        arrays[f"obs_std.{k}"] = rng.uniform(0.5, 2.0, n).astype(np.float32)
    arrays["q_default"] = np.array([-0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 1.0, -1.5, 0.1, 1.0, -1.5], np.float32)
    return rt.Policy.from_arrays(arrays, "random")


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _stats(seconds: list[float]) -> dict:
    us = np.asarray(seconds) * 1e6
    return {"median_us": round(float(np.median(us)), 2), "p99_us": round(float(np.percentile(us, 99)), 2),
            "max_us": round(float(us.max()), 1), "calls": int(us.size)}


def time_controller(variant: str, calls: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    rl2ac = rt.RL2AC(rt.ControllerParams(kp=30.0, kd=0.75, kappa=1.2, lambda0=3.0, k0=20.0, tau_limit=33.5,
                                         variant=variant))
    n = 64  # input sets cycled through, made up front
    a, q_ref, q = (rng.normal(0, 0.2, (n, 12)) for _ in range(3))
    qd, tau = rng.normal(0, 2, (n, 12)), rng.normal(0, 5, (n, 12))
    stance = np.repeat(rng.random((n, 4)) < 0.6, 3, axis=1).astype(np.float64)
    times = []
    for i in range(calls + 200):
        j = i % n
        t0 = time.perf_counter()
        rl2ac.step(a[j], q_ref[j], q[j], qd[j], tau[j], stance[j])
        times.append(time.perf_counter() - t0)
    return _stats(times[200:])  # the first calls warm caches


def time_policy(policy: rt.Policy, calls: int, seed: int = 0) -> tuple[dict, dict]:
    rng = np.random.default_rng(seed)
    n = 64
    omega, gravity, cmd = rng.normal(0, 1, (n, 3)), rng.normal(0, 1, (n, 3)), rng.normal(0, 0.5, (n, 3))
    q, qd, last = rng.normal(0, 0.3, (n, 12)), rng.normal(0, 2, (n, 12)), rng.normal(0, 1, (n, 12))
    history = rt.History(np.zeros(45, np.float32), policy.meta["env"]["history"])
    t_obs, t_act = [], []
    for i in range(calls + 50):
        j = i % n
        t0 = time.perf_counter()
        o = rt.observation(policy.meta, policy.q_default, omega[j], gravity[j], cmd[j], q[j], qd[j], last[j])
        history.push(o)
        t1 = time.perf_counter()
        out = policy.act(history.newest, history.flat)
        policy.joint_targets(out.action)
        t2 = time.perf_counter()
        t_obs.append(t1 - t0)
        t_act.append(t2 - t1)
    return _stats(t_act[50:]), _stats(t_obs[50:])


def main(args: Args) -> dict:
    policy = rt.load(args.policy) if args.policy else random_policy()
    results = {f"controller_{v}": time_controller(v, args.controller_calls) for v in rt.VARIANTS}
    results["policy"], results["observation_and_history"] = time_policy(policy, args.policy_calls)
    budget = {"controller_substep_us": 1000.0, "policy_step_us": 20000.0}
    for v in rt.VARIANTS:
        results[f"controller_{v}"]["fraction_of_1ms"] = round(results[f"controller_{v}"]["median_us"] / 1000.0, 4)
    per_policy_step = (results["policy"]["median_us"] + results["observation_and_history"]["median_us"]
                       + 20 * results["controller_diagonal"]["median_us"])
    results["per_20ms_policy_step_diagonal_us"] = round(per_policy_step, 1)
    assert "jax" not in sys.modules, "the numpy runtime imported jax"
    payload = {
        "benchmark": "numpy_runtime", "args": dataclasses.asdict(args), "budget": budget, "results": results,
        "device": {"platform": "cpu", "device_kind": cpu_name(), "cpu": cpu_name(), "cpu_count": os.cpu_count(),
                   "jax": None, "mujoco": None,
                   "python": platform.python_version(), "numpy": np.__version__,
                   "threads": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}},
        "policy": policy.meta.get("source", ""),
        "jax_imported": "jax" in sys.modules,
    }
    text = json.dumps(payload, indent=2)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
