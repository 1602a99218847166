"""Benchmark: do the sweeps' results hold at a converged contact solve? (MJX; on a 2-core CPU 382 s
at 3:5 and 780 s at 10:20 for five conditions x four modes at 8 robots x 10 s, measured 2026-12-21)

    python -m studies.solver_disturbed --solvers 3:5 10:20 --num-robots 8 --seconds 5 \
        --out benchmarks/out/solver_disturbed.json

The env solves contact with 3 Newton iterations and 5 line-search steps (EnvConfig). That was
checked on an open-loop trot (studies/solver_convergence.py: 3 iterations within 0.012 m/s of
10). Under a disturbance a compensator can add up to its bound (15 Nm for the DOB) to the PD, and
after one such policy step (at w_c 30) MJX at 3 iterations and MuJoCo C part by 0.14 rad/s
(tests/test_numpy_runtime.py). This runs the shipped policy with PD and the compensators at their
defaults on the same robots (same starts and seeds) at each solver setting, and reports per
(condition, mode) v_x [95% CI], fall rate and tracking error, and against the last (most
converged) setting: the mean and largest per-robot |delta v_x| and how many robots fall in one
and not the other. A difference between settings that is larger than the difference between
modes would make the sweeps' ranking an artefact of the solver. `--law-settings LAW:KEY=VALUE`
sets the other laws off their defaults (`dob:inertia_scale=0`: the DOB without its q-dot term).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import tyro

from benchmarks._common import device_info, write_json
from studies.reference_now import TABLE
from eval import policies, sweeps
from rl2ac_jax import laws as laws_lib
from rl2ac_jax.controller import PAPER_SETTINGS

MODES = ("baseline", "proposed", "integral_now", "dob")


def _solver(text: str) -> tuple[int, int]:
    """'ITERATIONS:LS_ITERATIONS' -> (iterations, ls_iterations)."""
    try:
        it, ls = (int(x) for x in text.split(":"))
    except ValueError:
        raise SystemExit(f"error: --solvers takes ITERATIONS:LS_ITERATIONS pairs such as 3:5; got {text!r}") from None
    if it < 1 or ls < 1:
        raise SystemExit(f"error: --solvers {text!r}: iterations and line-search steps must be >= 1")
    return it, ls


def _law_settings(items: tuple[str, ...], modes: tuple[str, ...]) -> dict:
    """('LAW:KEY=VALUE', ...) -> {law: {key: float}} for the other laws (integral*, dob*) of the
    chosen modes; RL2AC's settings are the condition's paper ones."""
    laws = {sweeps.MODE_SPECS[m].law for m in modes} - {l for l in laws_lib.NAMES if l.startswith("rl2ac")}
    out: dict = {}
    for item in items:
        law, _, kv = item.partition(":")
        key, eq, value = kv.partition("=")
        fields = {f.name for f in dataclasses.fields(laws_lib.get(law).params)} if law in laws else set()
        try:
            number = float(value)
        except ValueError:
            number = None
        if not eq or key not in fields or number is None:
            raise SystemExit(f"error: --law-settings {item!r}: want LAW:KEY=NUMBER with LAW one of the chosen modes' "
                             f"laws {sorted(laws)} and KEY a field of its Params (e.g. dob:inertia_scale=0)")
        out.setdefault(law, {})[key] = number
    return out


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: str | None = None  # default: the shipped policy
    solvers: tuple[str, ...] = ("3:5", "10:20")  # ITERATIONS:LS_ITERATIONS; the last is the reference
    num_robots: int = 8
    seconds: float = 5.0
    warmup: float = 1.0  # seconds left out of the means
    seed: int = 0
    only: str = "nominal,payload_10kg,rf_torque_hip_mirrored"  # within nominal + COMPENSATOR_DISTURBANCES
    modes: str = ",".join(MODES)  # within eval/sweeps.py MODE_SPECS; each at its defaults
    law_settings: tuple[str, ...] = ()  # LAW:KEY=VALUE for the other laws, e.g. dob:inertia_scale=0
    out: str = "benchmarks/out/solver_disturbed.json"


def main(args: Args) -> dict:
    solvers = [_solver(s) for s in args.solvers]
    keep = tuple(s.strip() for s in args.only.split(","))
    modes = tuple(s.strip() for s in args.modes.split(","))
    bad = sorted(set(keep) - set(TABLE)) + sorted(set(modes) - set(sweeps.MODE_SPECS))
    if bad or len(solvers) < 2 or args.num_robots < 1 or not args.seconds > args.warmup >= 0:
        raise SystemExit(f"error: need --only within {tuple(TABLE)} and --modes within {sweeps.MODES} (got {bad}), "
                         f"two or more --solvers, --num-robots >= 1 and --seconds > --warmup >= 0")
    law_settings = _law_settings(args.law_settings, modes)
    policy, label = policies.resolve(args.checkpoint)
    conds = [sweeps.Condition(n, TABLE[n][0], command=TABLE[n][1], settings=dict(PAPER_SETTINGS[TABLE[n][2]]),
                              modes=modes, law_settings=law_settings) for n in keep]
    runs = []  # per solver: (iterations, ls, seconds, groups)
    for it, ls in solvers:
        t0 = time.perf_counter()
        groups = sweeps.run(conds, policy, num_robots=args.num_robots, seconds=args.seconds, seed=args.seed,
                            warmup=args.warmup, progress=False,
                            env_overrides={"solver_iterations": it, "ls_iterations": ls})
        runs.append((it, ls, time.perf_counter() - t0, groups))
        print(f"solver {it}:{ls}: {runs[-1][2]:.0f} s", flush=True)
    ref = {(g.condition.name, g.mode): g for g in runs[-1][3]}
    rows = []
    for it, ls, wall, groups in runs:
        for g in groups:
            r = sweeps.summary_row(g)
            r0 = ref[(g.condition.name, g.mode)].per_robot
            dvx = np.abs(g.per_robot["mean_vx"] - r0["mean_vx"])  # [robots], paired: same robot, same seed
            r.update(solver_iterations=it, ls_iterations=ls, wall_s=wall,
                     vs_reference={"mean_abs_dvx": float(dvx.mean()), "max_abs_dvx": float(dvx.max()),
                                   "fall_disagreements": int((g.per_robot["fell"] != r0["fell"]).sum())})
            rows.append(r)
            v = r["vs_reference"]
            print(f"{it:2d}:{ls:<2d} {r['condition']:24s} {r['mode']:13s} v_x {r['mean_vx']:.3f} "
                  f"[{r['vx_ci95'][0]:.3f}, {r['vx_ci95'][1]:.3f}]  falls {r['fall_rate']:.2f}  "
                  f"track {r['tracking_error']:.3f}  |dv_x| vs {solvers[-1][0]}:{solvers[-1][1]} "
                  f"{v['mean_abs_dvx']:.3f} (max {v['max_abs_dvx']:.3f})  fall disagreements "
                  f"{v['fall_disagreements']}", flush=True)
    payload = {"rows": rows, "solvers": [list(s) for s in solvers], "modes": list(modes), "device": device_info(),
               "settings": dict(dataclasses.asdict(args), policy=label)}
    write_json(args.out, payload)
    return payload


if __name__ == "__main__":
    main(tyro.cli(Args))
