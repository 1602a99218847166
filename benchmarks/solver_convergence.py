"""Benchmark: does the env's contact solve (Newton, 1 iteration) converge in a dynamic gait?

    python -m benchmarks.solver_convergence --out benchmarks/results/solver_convergence_cpu.json

MuJoCo C on the A1 MJCF, nominal robot, PD at 1 kHz (Kp 30, Kd 0.75) tracking an open-loop trot
(diagonal pairs half a period apart, thigh -push cos(phase), calf lifted -0.5 max(sin(phase), 0),
2.5 Hz) for 6 s. For each (iterations, line-search iterations) it reports the mean forward speed
after the first second, the mean stance-foot slip speed and the final trunk height, for three
push amplitudes. Converged settings agree with each other; a setting that does not converge gives
a different gait. No GPU: MuJoCo C's solver is the one MJX mirrors (same Newton iteration).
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
    out: str = "benchmarks/out/solver_convergence.json"


def trot(iterations: int, ls_iterations: int, push: float, seconds: float, freq: float) -> dict:
    m = a1_model.load_mj_model()
    m.opt.iterations, m.opt.ls_iterations = iterations, ls_iterations
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(c.HOME_KEYFRAME).id)
    mujoco.mj_forward(m, d)
    feet = list(a1_model.model_ids(m).foot_geoms)
    dt, n, t0 = m.opt.timestep, int(seconds / m.opt.timestep), int(1.0 / m.opt.timestep)
    prev, slips, x_start = d.geom_xpos[feet].copy(), [], None
    for i in range(n):
        ph = 2 * np.pi * (freq * i * dt + PHASE)
        q = c.Q_DEFAULT.reshape(4, 3).copy()
        q[:, 1] += -push * np.cos(ph)
        q[:, 2] += -0.5 * np.maximum(np.sin(ph), 0.0)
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


def main(args: Args) -> dict:
    rows = []
    for spec in args.solvers:
        it, ls = (int(x) for x in spec.split(":"))
        for push in args.pushes:
            r = {"iterations": it, "ls_iterations": ls, **trot(it, ls, push, args.seconds, args.freq)}
            rows.append(r)
    ref = {r["push"]: r for r in rows if (r["iterations"], r["ls_iterations"]) == (50, 50)}
    for r in rows:  # speed error against the converged solve, same push
        if r["push"] in ref:
            r["vx_minus_converged"] = r["vx"] - ref[r["push"]]["vx"]
    payload = {"benchmark": "solver_convergence", "device": device_info(), "mujoco": mujoco.__version__,
               "seconds": args.seconds, "freq_hz": args.freq, "kp": c.KP, "kd": c.KD, "rows": rows}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
