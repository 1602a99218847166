"""`python -m eval.sim2sim`: the A1 in native MuJoCo (C, mj_step at 1 ms), run by the numpy runtime.

    python -m eval.sim2sim --checkpoint untrained --seconds 2
    python -m eval.sim2sim --checkpoint policy.npz --disturbance heavy_load --out sim2sim.json
    python -m eval.sim2sim --checkpoint checkpoints/rl2ac_a1 --viewer

A sim-to-sim check of the MJX results, as done before hardware: a second simulator (MuJoCo C,
float64, the same MJCF from envs.a1.model.load_mj_model), driven the way the robot's computer
would drive it (rl2ac_jax/numpy_runtime.py, no JAX in the loop). The loop (eval/native_a1.py) is
the env's (envs/a1/env.py `step_with_model` / `substeps`), written against MuJoCo's C API:

    every 20 ms   o_t (env `_policy_obs`, legged_gym noise) -> history -> policy (numpy)
                  a = q_default + 0.25 clip(action, +-10),  q_ref = q_r + q_default
    every 1 ms    stance = foot contacts (dist < 1 mm) x adapt -> RL2AC (numpy) -> actuator model
                  (envs/a1/actuator.py: strength, clip 33.5 Nm, friction, damping) -> mj_step

Disturbances are envs/a1/disturbance.py's, applied as the env applies them: the payload's mass,
CoM and inertia written into the trunk by envs.a1.model.add_payload (then mj_setConst, which
MJX skips: MuJoCo issue 1607, measured negligible in tests/test_a1_model.py), the external joint
torque in qfrc_applied, the push in xfrc_applied on the trunk, friction / damping / motor
strength in the actuator model. Modes are the sweeps': "original" (no disturbance, PD),
"baseline" (disturbance, PD: RL2AC with adapt = 0 is exactly PD), "proposed" (disturbance,
RL2AC), and the numpy runtime's other laws "integral_now", "dob", "dob_now" (disturbance, the
law at the env's defaults or `--law-settings`). Each robot starts as the env starts one (home
pose, joint noise 0.1 rad, random heading, Table II Kp / Kd / motor-strength factors; numpy's
RNG, so not the MJX robots' draws; `--start mjx` takes the start from the MJX env's reset
instead). Metrics are the sweeps' (eval.sweeps
summary rows: mean_vx, fall_rate, tracking_error, gait_frequency, ...), plus "vx" and "fall".

Differences from the MJX env, by construction: flat ground only; contacts in MuJoCo C exist
only within the geoms' margin, so foot contact is read as the env reads it, from the signed
foot-floor distance (mj_geomDistance, < 1 mm), not from d.contact; in the first substep after a
reset the env reads contacts left over from its template data, here they are the start pose's.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from typing import Optional, Sequence

import mujoco
import numpy as np
import tyro

from envs.a1 import disturbance as disturbance_lib
from envs.a1 import env as env_lib
from envs.a1 import model as a1_model
from eval import conditions
from eval.native_a1 import LAWS, NativeA1, Start, law_fields, numpy_disturbance, sample_start, simulate, start_from_env
from rl2ac_jax import numpy_runtime as rt
from rl2ac_jax.controller import PAPER_SETTINGS

# --disturbance NAME -> the sweeps' disturbance of that name (eval/conditions.py DISTURBANCES)
SIM2SIM_NAMES = {"none": "none", "heavy_load": "payload_19kg", "leg_torque": "rf_torque",
                 "leg_torque_hip_mirrored": "rf_torque_hip_mirrored", "lateral_torque": "dumbbell_3kg_right",
                 "sim_to_real": "sim_to_real"}
# name -> (disturbance factory, PAPER_SETTINGS key)
DISTURBANCES = {name: ((lambda n=table_name: conditions.disturbance(n)), conditions.DISTURBANCES[table_name][1])
                for name, table_name in SIM2SIM_NAMES.items()}
# the sweeps' modes; the laws beside RL2AC run at the env's defaults or --law-settings (eval/native_a1.py LAWS)
MODES = ("original", "baseline", "proposed") + tuple(law for law in LAWS if law != "rl2ac")


def run(policy: rt.Policy, disturbance: str = "none", modes: Optional[Sequence[str]] = None, seconds: float = 10.0,
        num_robots: int = 1, seed: int = 0, command=(0.5, 0.0, 0.0), settings: Optional[dict] = None,
        variant: str = "diagonal", obs_noise: Optional[float] = None, push_force=None, start: str = "native",
        viewer=None, label: str = "", law_settings: Optional[dict] = None,
        fall_height: Optional[float] = None) -> dict:
    """Every mode x robot for one disturbance; returns {"rows": sweep summary rows, "settings": ...}.
    settings: RL2AC's (proposed); law_settings: the other laws' (their Params fields); fall_height:
    None the evaluation's fall rule (eval/programs.py EVAL_FALL_HEIGHT, as `python -m eval`)."""
    from eval import programs, sweeps
    from eval.rollout import Record

    if disturbance not in DISTURBANCES:
        raise ValueError(f"unknown disturbance {disturbance!r}; choose from {', '.join(DISTURBANCES)}")
    make, settings_key = DISTURBANCES[disturbance]
    dist = make()
    if push_force is not None:
        dist = dist.replace(push_force=np.asarray(push_force, np.float32))
    settings = dict(PAPER_SETTINGS[settings_key] if settings is None else settings)
    modes = tuple(modes or (("original",) if disturbance == "none" and push_force is None else ("baseline", "proposed")))
    bad = [mo for mo in modes if mo not in MODES]
    if bad:
        raise ValueError(f"unknown mode {bad[0]!r}; choose from {', '.join(MODES)}")
    law_settings = dict(law_settings or {})
    per_mode = _per_mode_settings(law_settings, [mo for mo in modes if mo in LAWS])
    # the sweeps' evaluation env: no auto-reset, the evaluation's fall rule
    cfg = programs.eval_config("rl2ac", variant, **({} if fall_height is None else {"fall_height": fall_height}))
    starts = _starts(start, num_robots, seed, command, cfg)
    cond = sweeps.Condition(disturbance, dist, command=tuple(float(x) for x in command), settings=settings, modes=modes)
    warmup = min(1.0, seconds / 4)
    rows, timings = [], []
    for mode in modes:
        d = numpy_disturbance(disturbance_lib.none() if mode == "original" else dist)
        recs = []
        for r, st in enumerate(starts):
            law = mode if mode in LAWS else "rl2ac"
            rec, timing = simulate(policy, d, st, seconds, viewer, adapt=0.0 if mode in ("original", "baseline") else 1.0,
                                   settings=settings if law == "rl2ac" else per_mode[mode],
                                   variant=variant, obs_noise=obs_noise,
                                   seed=(seed, r, 1), cfg=cfg, law=law)
            recs.append(rec)
            timings.append(timing)
        T = min(len(x["alive"]) for x in recs)
        stacked = Record(**{k: np.stack([x[k][:T] for x in recs], axis=1) for k in recs[0]})  # [T, R, ...]
        # the sweeps' own metric code on a one-group batch (eval/sweeps.py group, summary_row)
        group = sweeps.group(cond, mode, stacked, cfg.sim.dt * cfg.sim.n_substeps, warmup)
        row = sweeps.summary_row(group)
        row.update(vx=row["mean_vx"], fall=row["fall_rate"], simulator="mujoco-c")
        rows.append(row)
    mean = lambda k: float(np.mean([t[k] for t in timings]))  # noqa: E731
    return {"experiment": "sim2sim", "rows": rows, "settings": {
        "simulator": f"MuJoCo C {mujoco.__version__}, mj_step at {cfg.sim.dt * 1e3:g} ms, flat ground",
        "policy": label, "disturbance": disturbance, "push_force": None if push_force is None else list(push_force),
        "seconds": seconds, "num_robots": num_robots, "seed": seed, "variant": variant, "start": start,
        "fall_height": cfg.termination.fall_height,
        "law_settings": law_settings,
        "obs_noise": cfg.obs_noise if obs_noise is None else obs_noise, "randomize_actuator": cfg.randomize_actuator,
        "wall_s": round(sum(t["wall_s"] for t in timings), 3), "real_time_factor": mean("real_time_factor"),
        "policy_step_us": mean("policy_us"), "controller_step_us": mean("controller_us")}}


def _starts(kind: str, num_robots: int, seed: int, command, cfg) -> list[Start]:
    if kind == "native":
        mj = a1_model.load_mj_model()
        return [sample_start(np.random.default_rng([seed, r, 0]), command, cfg, mj) for r in range(num_robots)]
    if kind == "mjx":  # the MJX env's own reset (one robot per key fold_in(PRNGKey(seed), r))
        import jax

        env = env_lib.A1Env(cfg)
        reset = jax.jit(lambda k: env.reset_with(k, command=np.asarray(command, np.float32)))
        return [start_from_env(reset(jax.random.fold_in(jax.random.PRNGKey(seed), r))) for r in range(num_robots)]
    raise ValueError(f"--start must be 'native' or 'mjx' (got {kind!r})")


def load_runtime(checkpoint: Optional[str]) -> tuple[rt.Policy, str]:
    """(numpy policy, label) from an exported .npz, a checkpoint folder, 'untrained' or None (shipped)."""
    if checkpoint is not None and checkpoint.endswith(".npz"):
        p = rt.load(checkpoint)
        return p, f"{checkpoint} ({p.meta.get('source', '')})"
    from eval import export, policies

    policy, label = policies.resolve(checkpoint)
    return rt.Policy.from_arrays(export.policy_arrays(policy, label), label), label


@dataclasses.dataclass(frozen=True)
class Args:
    checkpoint: Optional[str] = None
    """An exported .npz, a checkpoint folder, or 'untrained' (random weights); default the shipped one."""
    disturbance: str = "none"
    """none, heavy_load (19 kg), leg_torque (RF leg), leg_torque_hip_mirrored (its hip part mirrored, as the
    sweeps' rf_torque_hip_mirrored), lateral_torque (3 kg, 0.3 m right), sim_to_real."""
    modes: Optional[str] = None
    """Comma-separated of original, baseline, proposed, integral_now, dob, dob_now (the other laws at
    the env's defaults or --law-settings); default original (none) or baseline,proposed."""
    seconds: float = 10.0
    num_robots: int = 1
    """Robots per mode, run one after the other (starts drawn per robot from --seed)."""
    seed: int = 0
    command: tuple[float, float, float] = (0.5, 0.0, 0.0)
    variant: str = "diagonal"
    kappa: Optional[float] = None
    lambda0: Optional[float] = None
    k0: Optional[float] = None
    """RL2AC settings; default the paper's for the disturbance (controller.PAPER_SETTINGS)."""
    law_settings: tuple[str, ...] = ()
    """KEY=VALUE settings of the other laws' modes (numpy_runtime's IntegralParams / DOBParams
    fields), e.g. `--law-settings cutoff=5 inertia_scale=0`; MODE:KEY=VALUE sets one mode only,
    e.g. `--modes dob,dob_now --law-settings dob_now:cutoff=5`; default the env's."""
    obs_noise: Optional[float] = None
    """Observation noise level; default the env's (1.0, legged_gym)."""
    push_force: Optional[tuple[float, float, float]] = None
    """A constant world-frame force on the trunk (N), added to the disturbance."""
    start: str = "native"
    """native (numpy draws, the env's distributions) or mjx (the MJX env's reset, needs jax)."""
    fall_height: Optional[float] = None
    """m: also count a robot as fallen when its trunk origin sinks below this (the training env's
    rule, 0.12); default the evaluation's rule, as `python -m eval` (trunk contact or tilt)."""
    viewer: bool = False
    """Watch in mujoco.viewer (needs a display)."""
    out: Optional[str] = None
    """Write the metrics JSON here."""


def _per_mode_settings(law_settings: dict, others: Sequence[str]) -> dict:
    """{mode: its Params settings} from --law-settings keys KEY (every mode whose law has the field)
    and MODE:KEY (that mode only, applied after the others)."""
    out = {mo: {} for mo in others}
    for scoped in (False, True):
        for key, value in law_settings.items():
            mode, _, field = key.rpartition(":")
            if bool(mode) != scoped:
                continue
            targets = [mode] if scoped else [mo for mo in others if field in law_fields(mo)]
            if scoped and mode not in others:
                raise ValueError(f"--law-settings {key!r}: {mode!r} is not one of the chosen law modes "
                                 f"{others or '(none)'}; add it to --modes or drop the prefix")
            if not targets or field not in law_fields(targets[0]):
                fields = sorted({f for mo in targets or others for f in law_fields(mo)})
                raise ValueError(f"--law-settings {key!r} is a setting of none of the modes {targets or others or '(none)'}; "
                                 f"choose from {', '.join(fields) or 'integral_now, dob or dob_now modes first'}")
            for mo in targets:
                out[mo][field] = value
    return out


def _error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


class PassiveViewer:
    """mujoco.viewer's passive window, re-opened on each run's model and data."""

    def __init__(self):
        self.handle = None

    def attach(self, sim: NativeA1) -> None:
        import mujoco.viewer

        if self.handle is not None:
            self.handle.close()
        self.handle = mujoco.viewer.launch_passive(sim.model, sim.data)

    def is_running(self) -> bool:
        return self.handle is not None and self.handle.is_running()

    def sync(self) -> None:
        self.handle.sync()


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform == "darwin"


def main(argv=None) -> int:
    args = tyro.cli(Args, args=argv)
    if not args.seconds > 0:
        return _error(f"--seconds must be > 0 (got {args.seconds})")
    if args.num_robots < 1:
        return _error(f"--num-robots must be >= 1 (got {args.num_robots})")
    if args.fall_height is not None and not args.fall_height >= 0:
        return _error(f"--fall-height must be >= 0 m (got {args.fall_height}); 0.12 is the training env's rule")
    if args.variant not in rt.VARIANTS:
        return _error(f"--variant must be one of {rt.VARIANTS} (got {args.variant!r})")
    if args.viewer and not has_display():
        return _error("--viewer needs a display (DISPLAY / WAYLAND_DISPLAY is not set); run without --viewer")
    from rl2ac_jax.checkpoint_io import CheckpointError

    try:
        policy, label = load_runtime(args.checkpoint)
    except (CheckpointError, FileNotFoundError, ValueError) as e:
        return _error(f"{str(e).splitlines()[0] if str(e) else type(e).__name__} "
                      "(pass --checkpoint PATH or policy.npz, or --checkpoint untrained)")
    _, key = DISTURBANCES.get(args.disturbance, (None, "heavy_load"))
    settings = dict(PAPER_SETTINGS[key])
    settings.update({k: v for k, v in (("kappa", args.kappa), ("lambda0", args.lambda0), ("k0", args.k0)) if v is not None})
    modes = None if args.modes is None else [x.strip() for x in args.modes.split(",")]
    law_settings = {}
    for item in args.law_settings:
        key, sep, value = item.partition("=")
        try:
            law_settings[key.strip()] = float(value)
        except ValueError:
            return _error(f"--law-settings {item!r}: must be KEY=NUMBER, e.g. cutoff=5")
    viewer = PassiveViewer() if args.viewer else None
    try:
        payload = run(policy, args.disturbance, modes, args.seconds, args.num_robots, args.seed, args.command,
                      settings, args.variant, args.obs_noise, args.push_force, args.start, viewer, label,
                      law_settings=law_settings, fall_height=args.fall_height)
    except ValueError as e:
        return _error(str(e).splitlines()[0])
    from eval import io, tables

    print("\n".join(tables.table(payload["rows"])))
    s = payload["settings"]
    print(f"MuJoCo C, {s['seconds']:g} s x {s['num_robots']} robot(s) per mode: wall {s['wall_s']:.2f} s "
          f"(x{s['real_time_factor']:.1f} real time); policy step {s['policy_step_us']:.0f} us, "
          f"controller step {s['controller_step_us']:.1f} us (numpy runtime, in the loop)")
    if args.out:
        payload["settings"].setdefault("device", io.host_info())
        io.write_json(args.out, payload)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
