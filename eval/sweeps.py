"""A sweep: conditions x modes x robots in one jitted rollout, and its statistics.

A Condition is one disturbance (data, envs/a1/disturbance.py) with a command and the RL2AC
settings (kappa, lambda0, k0) to use for it; with a grid {axis: values} it runs at every point of
the grid, each point a condition of its own (eval/grid_axes.py), and `grid_axes.grid_metrics`
gives its metrics back with the grid's axes. Each condition runs some of the modes of Section VI:
"original" (PD, no disturbance), "baseline" (PD, with the disturbance), "proposed" (RL2AC, with
the disturbance), each over `num_robots` robots with randomized initial states (joint angles,
heading) and Table II actuator factors. All robots of all groups go into one batch (split into
equal chunks if it exceeds max_batch, `chunk_size`), so one compiled program serves the whole experiment.

The robots are paired: robot i of every group (every condition and mode, in whichever program
and chunk it runs) is the same robot, its reset key fold_in(PRNGKey(seed), i) (eval/batch.py),
so it starts from the same joint angles and heading with the same Table II actuator factors and
observation noise. A difference between two groups' per-robot metrics (`Group.per_robot`,
robot i against robot i) is a paired difference: the disturbance, mode or law is all that
differs.

The modes run the alternatives on the same robots and seeds (`MODE_SPECS`): RL2AC's
ablations "no_composite" (kappa = 0), "no_forgetting" (lambda0 = 0), "ungated" (no stance
gating), "full" (the 12 x 12 variant), and the other laws "integral" and "dob", with
"integral_now" and "dob_now" referenced to the CENet's reference for now (rl2ac_jax/laws.py). Robots of the same (law, variant) share one program; the original,
baseline, proposed and the settings-only ablations all run in the RL2AC program.

Each robot is a `Row` (eval/batch.py, which stacks rows into a batch); the jitted programs come
from eval/programs.py, keyed by the env config, the batch's shapes and in_axes and the steps.
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Sequence

import jax
import numpy as np
from tqdm.auto import tqdm

from envs.a1 import disturbance as dist_lib
from eval import batch as batch_lib
from eval import grid_axes, metrics, programs
from eval.batch import Row
from rl2ac_jax import controller as ctrl_lib
from rl2ac_jax import sharding


@dataclasses.dataclass(frozen=True)
class ModeSpec:
    """How a mode runs: the law (rl2ac_jax/laws.py), its variant (None: the run's), whether it
    adapts (adapt flag) and carries the condition's disturbance, and settings it overrides."""

    law: str = "rl2ac"
    adapt: bool = True
    disturbed: bool = True
    variant: Optional[str] = None
    overrides: tuple = ()  # ((field, value), ...) on top of the condition's settings


MODE_SPECS = {
    "original": ModeSpec(adapt=False, disturbed=False),
    "baseline": ModeSpec(adapt=False),
    "proposed": ModeSpec(),
    "no_composite": ModeSpec(overrides=(("kappa", 0.0),)),
    "no_forgetting": ModeSpec(overrides=(("lambda0", 0.0),)),
    "ungated": ModeSpec(law="rl2ac_ungated"),
    "full": ModeSpec(variant="full"),
    "integral": ModeSpec(law="integral"),
    "dob": ModeSpec(law="dob"),
    "integral_now": ModeSpec(law="integral_now"),
    "dob_now": ModeSpec(law="dob_now"),
}
MODES = tuple(MODE_SPECS)
CLIMB_HEIGHT = 0.3  # m: a robot "climbed" the stairs when its base rose two 0.15 m steps (Fig. 9)


@dataclasses.dataclass(frozen=True)
class Condition:
    name: str
    disturbance: dist_lib.Disturbance
    command: tuple[float, float, float] = (0.5, 0.0, 0.0)  # the paper's [0.5, 0, 0] m/s
    settings: dict = dataclasses.field(default_factory=lambda: dict(ctrl_lib.PAPER_SETTINGS["heavy_load"]))
    # Settings of the other laws, {"integral": {"ki": ...}, "dob": {"cutoff": ...}}; missing
    # fields keep the env's defaults (envs/a1/constants.py).
    law_settings: dict = dataclasses.field(default_factory=dict)
    modes: tuple[str, ...] = ("baseline", "proposed")
    value: Optional[float] = None  # x-axis value of a series (payload kg, command m/s, ...)
    # (grid kind, tile type, level) of envs/a1/terrain.py, e.g. ("stairs", "stairs_up", -1) for
    # Fig. 9's 0.15 m steps; None: flat ground. All conditions of one run share the grid kind.
    terrain: Optional[tuple[str, str, int]] = None
    # {axis: values}, the first axis slowest: the condition runs at every point of the grid, each
    # point named "NAME|<its coordinates>" (eval/grid_axes.py points). "start" sets Γ0 from the
    # point's k0 (conditions.gamma0), "law" names the law the other axes set (default RL2AC), any
    # other axis is a field of that law's settings, on top of `settings`. {}: one condition.
    grid: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class Group:
    """The robots of one (condition, mode): metrics per robot and mean traces for the plots."""

    condition: Condition  # a grid's point: the point's own condition (its name, its settings)
    mode: str
    per_robot: dict  # name -> [R]
    mean_trace: dict  # name -> [T, ...] mean over robots
    sample: dict  # name -> [T, ...] of robot 0 (gait diagram, gains)
    path: np.ndarray  # [T, R, 2] in the start frame
    grid_condition: Optional[Condition] = None  # the grid condition `condition` is a point of
    grid_index: tuple = ()  # the point's place in that grid, one index per axis


def mode_settings(cond: Condition, mode: str) -> dict:
    """The settings a (condition, mode)'s robots run with: the condition's RL2AC settings with the
    mode's overrides, or the condition's settings of the mode's law."""
    spec = MODE_SPECS[mode]
    if spec.law.startswith("rl2ac"):
        return {**cond.settings, **dict(spec.overrides)}
    return dict(cond.law_settings.get(spec.law, {}))


def rows(conditions: Sequence[Condition], num_robots: int) -> tuple[list, list[Row]]:
    """(groups [(condition, mode)], rows): num_robots Rows per group, group by group, a grid
    condition's points (grid_axes.points) in its place; row.robot is the robot's index within its
    group (the same robot in every group)."""
    groups, out = [], []
    for cond in (p for c in conditions for p, _ in grid_axes.points(c)):
        for mode in cond.modes:
            if mode not in MODES:
                raise ValueError(f"condition {cond.name!r}: unknown mode {mode!r}; choose from {MODES}")
            gi = len(groups)
            groups.append((cond, mode))
            spec = MODE_SPECS[mode]
            row = Row(gi, cond.disturbance if spec.disturbed else dist_lib.none(), cond.command, adapt=spec.adapt,
                      settings=mode_settings(cond, mode), tile=tuple(cond.terrain[1:]) if cond.terrain else None)
            out += [dataclasses.replace(row, robot=i) for i in range(num_robots)]
    return groups, out


def _terrain_kind(conditions) -> str:
    kinds = {c.terrain[0] if c.terrain else "flat" for c in conditions}
    if len(kinds) > 1:
        raise ValueError(f"one sweep runs on one terrain grid; got {sorted(kinds)}")
    return kinds.pop()


def run(
    conditions: Sequence[Condition],
    checkpoint_policy,
    num_robots: int = 16,
    seconds: float = 10.0,
    seed: int = 0,
    variant: str = "diagonal",
    max_batch: int = 8192,
    warmup: float = 1.0,
    progress: bool = True,
    shard: bool = True,
    env_overrides: Optional[dict] = None,
) -> list[Group]:
    """Runs every (condition, mode) over num_robots robots; returns one Group each.

    With several devices (and shard=True) each chunk of robots is split over all of them.
    env_overrides: EnvConfig fields set on every program's env (e.g. the training physics
    `{"sim_dt": 0.005, "n_substeps": 4}`; default: the sweeps' 1 kHz physics).
    """
    if num_robots < 1:
        raise ValueError(f"num_robots={num_robots}: must be >= 1")
    if seconds <= 0:
        raise ValueError(f"seconds={seconds}: must be > 0")
    kind = _terrain_kind(conditions)
    groups, rs = rows(conditions, num_robots)
    # per group: the grid condition it is a point of (None: none) and its index there
    where = [(c if c.grid else None, index) for c in conditions for p, index in grid_axes.points(c) for _ in p.modes]
    by_program = programs_of(groups, rs, variant, kind, env_overrides)  # each program's robots run in chunks
    dt = programs.env(next(iter(by_program))).dt  # an env the sweep builds anyway
    steps = int(round(seconds / dt))
    order, records = [], []
    for config, members in by_program.items():
        order += members
        records.append(_run_program(config, [rs[i] for i in members], checkpoint_policy, steps, seed, max_batch,
                                    progress, shard))
    rec = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=1), *records)
    inverse = np.argsort(np.asarray(order))
    rec = jax.tree_util.tree_map(lambda x: x[:, inverse], rec)  # back to row order
    gidx = np.array([r.group for r in rs])
    return [dataclasses.replace(group(cond, mode, jax.tree_util.tree_map(lambda x: x[:, gidx == gi], rec), dt, warmup),
                                grid_condition=where[gi][0], grid_index=where[gi][1])
            for gi, (cond, mode) in enumerate(groups)]


def programs_of(groups, rs, variant: str = "diagonal", kind: str = "flat", env_overrides: Optional[dict] = None) -> dict:
    """{eval env config: [indices into rs]}: robots of one (law, variant) share one program."""
    out: dict = {}
    for i, r in enumerate(rs):
        spec = MODE_SPECS[groups[r.group][1]]
        out.setdefault(programs.eval_config(spec.law, spec.variant or variant, kind, **(env_overrides or {})),
                       []).append(i)
    return out


CHUNK_QUANTUM = 256  # above this many robots a chunk is a multiple of it, below a power of two
# The smallest chunk a batch is padded to (up to max_batch): with one size for all small batches,
# one compiled program serves them all (the tests run every sweep in chunks of 8).
MIN_CHUNK = 1


def chunk_size(B: int, max_batch: int, devices: int = 1) -> int:
    """Robots per chunk for B robots: as few chunks as max_batch allows, of equal size, padded little.

    ceil(B / max_batch) chunks share the robots evenly; each is rounded up to a power of two
    (up to CHUNK_QUANTUM robots) or to a multiple of CHUNK_QUANTUM, so a few batch shapes, and thus
    compiled programs, serve every experiment. Then it is rounded up to a multiple of `devices`,
    so the robots split evenly over them. payload_sweep's 10496 robots with max_batch 8192 run as
    2 x 5376 (2.4% padding); the old "a power of two up to max_batch" ran 2 x 8192 (56%)."""
    if B < 1 or max_batch < 1:
        raise ValueError(f"chunk_size(B={B}, max_batch={max_batch}): both must be >= 1")
    per = -(-B // -(-B // max_batch))  # ceil(B / n_chunks)
    if per <= CHUNK_QUANTUM:
        chunk = 1 << (per - 1).bit_length()
    else:
        chunk = -(-per // CHUNK_QUANTUM) * CHUNK_QUANTUM
    chunk = max(per, min(chunk, max_batch))
    return -(-chunk // devices) * devices


def _run_program(config, rows: Sequence[Row], checkpoint_policy, steps, seed, max_batch, progress, shard):
    """Records [T, len(rows), ...] of these rows' robots, all in the program of env `config`."""
    env = programs.env(config)
    B = len(rows)
    chunk = chunk_size(max(B, min(MIN_CHUNK, max_batch)), max_batch, jax.device_count())
    n_chunks = -(-B // chunk)
    records = []
    bar = tqdm(total=n_chunks, desc=f"rollouts ({config.law})", disable=not progress or n_chunks == 1,
               leave=False)
    for ci in range(n_chunks):
        idx = [min(i, B - 1) for i in range(ci * chunk, (ci + 1) * chunk)]  # pad the last chunk
        b = batch_lib.build(env, [rows[i] for i in idx], seed)  # keys from (seed, row.robot): paired
        program = programs.compiled(config, b, steps)
        model, state = b.model, program.start(b)
        if shard:  # robots split over every device (one program, SPMD)
            model, state = sharding.shard_batch((model, state), chunk)
        _, rec = program.rollout(sharding.replicate(checkpoint_policy) if shard else checkpoint_policy, model, state)
        records.append(jax.tree_util.tree_map(np.asarray, rec))
        bar.update(1)
    bar.close()
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=1)[:, :B], *records)


def finite_steps(r) -> np.ndarray:
    """[T, R] True where every recorded field of the robot is finite at that step."""
    leaves = jax.tree_util.tree_leaves(r)
    T, R = leaves[0].shape[:2]
    ok = np.ones((T, R), bool)
    for x in leaves:
        ok &= np.isfinite(np.asarray(x)).reshape(T, R, -1).all(-1)
    return ok


def hold_last_finite(r, ok: np.ndarray):
    """Each robot's records with every step where `ok` [T, R] is False replaced by its last finite
    step (zeros before the first): a robot whose simulation diverged stays where it was."""
    T, R = ok.shape
    last = np.maximum.accumulate(np.where(ok, np.arange(T)[:, None], -1), axis=0)  # [T, R]
    take, robots = np.maximum(last, 0), np.arange(R)[None, :]

    def hold(x):
        x = np.asarray(x)
        held = x[take, robots]
        return np.where((last >= 0).reshape((T, R) + (1,) * (x.ndim - 2)), held, np.zeros_like(x))

    return jax.tree_util.tree_map(hold, r)


def group(cond: Condition, mode: str, r, dt: float, warmup: float) -> Group:
    """The Group of one (condition, mode) from its robots' records r (rollout.Record [T, R, ...]).

    A robot whose simulation diverges (a NaN or inf in its records) has fallen from the step it
    appears, and its records hold their last finite values from there: its metrics stay finite,
    and per_robot["diverged"] marks it."""
    cmd = np.asarray(cond.command, np.float64)
    ok = finite_steps(r)
    diverged = ~ok.all(0)
    if diverged.any():
        r = hold_last_finite(r, ok)
    alive = r.alive * np.cumprod(ok, axis=0)
    per_robot = {
        "mean_vx": metrics.mean_velocity(r.v_body[..., 0], alive, dt, warmup),
        "mean_vy": metrics.mean_velocity(r.v_body[..., 1], alive, dt, warmup),
        "tracking_error": metrics.tracking_error(r.v_body[..., :2], cmd[:2], alive, dt, warmup),
        "fell": metrics.fell(alive),
        "time_to_fall": metrics.time_to_fall(alive, dt),
        "diverged": diverged.astype(np.float64),
    }
    path = metrics.path_in_start_frame(r.pos, r.yaw)
    per_robot["lateral_deviation"] = path[-1, :, 1]
    per_robot["height_gain"] = metrics.height_gain(r.pos[..., 2], alive)
    per_robot["max_height_gain"] = metrics.max_height_gain(r.pos[..., 2], alive)
    per_robot["yaw_drift"] = np.unwrap(r.yaw, axis=0)[-1] - r.yaw[0]
    t0 = int(round(warmup / dt))
    per_robot["gait_frequency"] = metrics.gait_frequency(r.contact[t0:], dt)  # [R, 4]
    per_robot["joint_amplitude"] = metrics.joint_amplitude(r.q[t0:])  # [R, 12]
    mean_trace = {
        "vx": r.v_body[..., 0].mean(1),
        "vx_lo": np.percentile(r.v_body[..., 0], 2.5, axis=1),
        "vx_hi": np.percentile(r.v_body[..., 0], 97.5, axis=1),
        "alive": alive.mean(1),
        "k_hat": r.k_hat.mean(1),
        "tau_comp": r.tau_comp.mean(1),
        "q_minus_qr": (r.q - r.q_ref).mean(1),
        "gravity": r.gravity.mean(1),
    }
    sample = {k: getattr(r, k)[:, 0] for k in ("q", "q_ref", "a", "k_hat", "tau_comp", "contact", "gravity", "com_xy", "pos")}
    return Group(cond, mode, per_robot, mean_trace, sample, path)


def summary_row(g: Group) -> dict:
    """The results.json row of a group (the results schema plus extra fields)."""
    vx, ci = metrics.mean_ci95(g.per_robot["mean_vx"])
    te, te_ci = metrics.mean_ci95(g.per_robot["tracking_error"])
    ttf = g.per_robot["time_to_fall"]
    fallen = ttf[np.isfinite(ttf)]
    lat, lat_ci = metrics.mean_ci95(g.per_robot["lateral_deviation"])
    gain = g.per_robot["height_gain"]
    return {
        "condition": g.condition.name,
        "mode": g.mode,
        "value": g.condition.value,
        "num_robots": int(g.per_robot["mean_vx"].size),
        "command": list(g.condition.command),
        "mean_vx": vx,
        "vx_ci95": list(ci),
        "fall_rate": float(g.per_robot["fell"].mean()),
        "diverged": int(g.per_robot["diverged"].sum()),  # robots whose simulation blew up (counted as falls)
        "time_to_fall": float(fallen.mean()) if fallen.size else None,
        "tracking_error": te,
        "tracking_error_ci95": list(te_ci),
        "lateral_deviation": lat,
        "lateral_deviation_ci95": list(lat_ci),
        "yaw_drift": float(g.per_robot["yaw_drift"].mean()),
        "height_gain": float(gain.mean()),
        "climb_rate": float((gain >= CLIMB_HEIGHT).mean()),
        "terrain": list(g.condition.terrain) if g.condition.terrain else None,
        "gait_frequency": g.per_robot["gait_frequency"].mean(0).tolist(),
        "joint_amplitude": g.per_robot["joint_amplitude"].mean(0).tolist(),
        "settings": mode_settings(g.condition, g.mode) if MODE_SPECS[g.mode].adapt else None,
        "paired": True,  # robot i here is robot i of every row (module doc): paired differences hold
    }
