"""Benchmark: does the env's contact solve (Newton, 1 iteration) converge in a dynamic gait?

    python -m studies.solver_convergence --out benchmarks/results/solver_convergence_cpu.json

MuJoCo C on the A1 MJCF, nominal robot, PD at 1 kHz (Kp 30, Kd 0.75) tracking an open-loop trot
(diagonal pairs half a period apart, thigh -push cos(phase), calf lifted -0.5 max(sin(phase), 0),
2.5 Hz) for 6 s. For each (iterations, line-search iterations) it reports the mean forward speed
after the first second, the mean stance-foot slip speed and the final trunk height, for three
push amplitudes. Converged settings agree with each other; a setting that does not converge gives
a different gait. No GPU: MuJoCo C's solver is the one MJX mirrors (same Newton iteration).
`--impratios 10 1` adds softer friction cones than the XML's 100 (which makes the solve harder).

    python -m studies.solver_convergence --engine mjx --solvers 1:5 2:5 3:5 10:20 --pushes -0.25

`--engine mjx` runs the same trot as policy actions through the env itself (A1Env, nominal robot,
no observation noise, command (0.5, 0, 0), 4 s, statistics after the first second) and adds what
the trainer sees: the trunk's vertical and roll/pitch speeds and the reward per second, term by
term, beside standing (zero action) at the same setting. `--sim-dts 0.001 0.005` also runs it at
legged_gym's 5 ms x 4 substeps (EnvConfig.sim.dt), against the 1 ms solve as the reference.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from envs.a1 import constants as c
from envs.a1 import model as a1_model

PHASE = np.array([0.0, 0.5, 0.5, 0.0])  # FR, FL, RR, RL: a trot


@dataclasses.dataclass(frozen=True)
class Args:
    solvers: tuple[str, ...] = ("1:5", "2:5", "3:5", "4:5", "4:8", "10:20", "50:50")  # iterations:ls_iterations
    pushes: tuple[float, ...] = (0.25, -0.25, 0.15)  # rad, thigh swing amplitude
    seconds: float = 6.0
    freq: float = 2.5  # Hz
    impratios: tuple[float, ...] = ()  # engine c: also run these friction-cone impratios (XML: 100)
    sim_dts: tuple[float, ...] = (0.001,)  # engine mjx: physics steps, s (0.005: legged_gym's 5 ms x 4)
    engine: str = "c"  # "c": MuJoCo C with its own PD loop; "mjx": the env's step and reward
    out: str = "benchmarks/out/solver_convergence.json"


def trot_offsets(t: float, push: float, freq: float) -> np.ndarray:
    """[4, 3] joint offsets from q_default at time t: thigh -push cos(phase), calf lifted in swing."""
    ph = 2 * np.pi * (freq * t + PHASE)
    q = np.zeros((4, 3))
    q[:, 1], q[:, 2] = -push * np.cos(ph), -0.5 * np.maximum(np.sin(ph), 0.0)
    return q


def trot(iterations: int, ls_iterations: int, push: float, seconds: float, freq: float,
         impratio: float | None = None) -> dict:
    m = a1_model.load_mj_model()
    m.opt.iterations, m.opt.ls_iterations = iterations, ls_iterations
    if impratio is not None:  # None: the XML's (100)
        m.opt.impratio = impratio
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(c.HOME_KEYFRAME).id)
    mujoco.mj_forward(m, d)
    feet = list(a1_model.model_ids(m).foot_geoms)
    dt, n, t0 = m.opt.timestep, int(seconds / m.opt.timestep), int(1.0 / m.opt.timestep)
    prev, slips, x_start = d.geom_xpos[feet].copy(), [], None
    for i in range(n):
        q = c.Q_DEFAULT.reshape(4, 3) + trot_offsets(i * dt, push, freq)
        tau = c.KP * (q.reshape(-1) - d.qpos[7:19]) - c.KD * d.qvel[6:18]
        d.ctrl[:] = np.clip(tau, -c.TORQUE_LIMIT, c.TORQUE_LIMIT)
        mujoco.mj_step(m, d)
        pos = d.geom_xpos[feet]
        if i == t0:
            x_start = d.qpos[0]
        if i > t0:
            touching = {g for k in range(d.ncon) for g in (d.contact[k].geom1, d.contact[k].geom2)}
            stance = np.array([f in touching for f in feet])
            if stance.any():
                slips.append(float(np.linalg.norm((pos - prev)[stance, :2], axis=1).mean() / dt))
        prev = pos.copy()
    return {"push": push, "vx": float((d.qpos[0] - x_start) / (seconds - 1.0)),
            "stance_slip": float(np.mean(slips)), "final_height": float(d.qpos[2])}


def trot_mjx(iterations: int, ls_iterations: int, pushes: tuple[float, ...], seconds: float,
             freq: float, sim_dt: float = c.SIM_DT) -> list[dict]:
    """The trot (and standing, push None) as actions of the env's 50 Hz step: speeds and reward."""
    import jax
    import jax.numpy as jnp

    from envs.a1.env import A1Env

    env = A1Env(auto_reset=False, obs_noise=0.0, randomize_actuator=False,
                solver_iterations=iterations, ls_iterations=ls_iterations,
                sim_dt=sim_dt, n_substeps=int(round(c.N_SUBSTEPS * c.SIM_DT / sim_dt)))
    start = jax.jit(env.reset_with)(jax.random.PRNGKey(0), command=jnp.array([0.5, 0.0, 0.0]))
    step = jax.jit(env.step)
    n, skip = int(seconds / env.dt), int(1.0 / env.dt)
    rows = []
    for push in (None, *pushes):
        s, acc = start, []
        for k in range(n):
            q = np.zeros((4, 3)) if push is None else trot_offsets(k * env.dt, push, freq)
            s = step(s, jnp.asarray(q.reshape(-1) / c.ACTION_SCALE, jnp.float32))
            if k >= skip:
                qvel = np.asarray(s.pipeline_state.qvel)
                acc.append({"vx": float(s.metrics["vx"]), "vz": float(s.obs["velocity"][2]),
                            "w_xy": float(np.linalg.norm(qvel[3:5])), "fall": float(s.metrics["fall"]),
                            "reward": float(s.reward),
                            **{k_[7:]: float(v) for k_, v in s.metrics.items() if k_.startswith("reward/")}})
        mean = {k_: float(np.mean([a[k_] for a in acc])) for k_ in acc[0]}
        rows.append({"iterations": iterations, "ls_iterations": ls_iterations, "sim_dt": sim_dt,
                     "push": "stand" if push is None else push, "vx": mean["vx"],
                     "vz_rms": float(np.sqrt(np.mean([a["vz"] ** 2 for a in acc]))),
                     "w_xy_rms": float(np.sqrt(np.mean([a["w_xy"] ** 2 for a in acc]))),
                     "falls": sum(a["fall"] for a in acc), "reward_per_s": mean["reward"] / env.dt,
                     "terms_per_s": {k_: mean[k_] / env.dt for k_ in mean
                                     if k_ not in ("vx", "vz", "w_xy", "fall", "reward")}})
    return rows


def main(args: Args) -> dict:
    if args.engine not in ("c", "mjx"):
        raise SystemExit(f"--engine must be 'c' or 'mjx', got {args.engine!r}")
    rows = []
    for spec in args.solvers:
        it, ls = (int(x) for x in spec.split(":"))
        if args.engine == "mjx":
            for dt in args.sim_dts:
                rows += trot_mjx(it, ls, args.pushes, min(args.seconds, 4.0), args.freq, dt)
            continue
        for imp in (None, *args.impratios):
            for push in args.pushes:
                r = {"iterations": it, "ls_iterations": ls, "impratio": imp if imp is not None else 100.0,
                     **trot(it, ls, push, args.seconds, args.freq, imp)}
                rows.append(r)
    converged = max((r["iterations"], r["ls_iterations"]) for r in rows)
    ref = {(r["push"], r.get("impratio")): r for r in rows  # mjx: at the finest sim_dt
           if (r["iterations"], r["ls_iterations"]) == converged and r.get("sim_dt", min(args.sim_dts)) == min(args.sim_dts)}
    for r in rows:  # speed error against the converged solve, same push (and impratio)
        if (r["push"], r.get("impratio")) in ref:
            r["vx_minus_converged"] = r["vx"] - ref[(r["push"], r.get("impratio"))]["vx"]
    payload = {"benchmark": "solver_convergence", "engine": args.engine, "device": device_info(), "mujoco": mujoco.__version__,
               "seconds": args.seconds, "freq_hz": args.freq, "kp": c.KP, "kd": c.KD, "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
