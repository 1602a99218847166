"""Running a sweep experiment: `Experiment`, the CLI's condition and mode selections, and
`run_experiment`, which runs an experiment's conditions as one batched sweep and writes
OUT/NAME/results.json, the report's CSVs and PNGs, and table.md with the paper's numbers beside ours.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from eval import batch, io, programs, sweeps
from eval.conditions import ROBUST_SETTINGS, base_name
from eval.tables import table


@dataclasses.dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    conditions: Optional[Callable] = None  # () -> list[Condition]
    report: Optional[Callable] = None  # (groups, rows, out) -> list of markdown lines
    paper: str = ""  # what the paper reports, for the table
    default_seconds: float = 10.0
    run: Optional[Callable] = None  # a custom runner (args) -> dict, for non-sweep experiments
    terrain: bool = False  # on terrain: runs the rough-terrain policy by default (eval.policies)
    rows_report: bool = False  # its report reads only the rows (groups may be None): eval.merge redraws it



def keep_modes(conditions, modes) -> list:
    """The conditions with only `modes` left in each, those left with none dropped: one law's
    grid of a gridded experiment (e.g. compensators' integral_now) without rerunning the others."""
    out = [dataclasses.replace(c, modes=tuple(m for m in c.modes if m in modes)) for c in conditions]
    return [c for c in out if c.modes]


def condition_modes(exp: Experiment) -> list[str]:
    """Every mode an experiment's conditions run, in order (what --keep-modes selects from)."""
    return list(dict.fromkeys(m for c in exp.conditions() for m in c.modes))


def condition_names(exp: Experiment) -> list[str]:
    """The names --conditions selects from: each condition's disturbance (its grid point's base), in order."""
    return list(dict.fromkeys(base_name(c.name) for c in exp.conditions()))


# Experiments whose conditions carry their own grid of settings (--rl2ac-settings would flatten it).
GRIDDED = ("compensators", "gain_sweep", "leakage_sweep")
RL2AC_FIELDS = batch.LAW_FIELDS["rl2ac"]


def parse_rl2ac_settings(text: str) -> dict:
    """'kappa=4.5,lambda0=1,k0=5' -> {"kappa": 4.5, ...}; a one-line ValueError on a bad entry.
    The word 'robust' stands for ROBUST_SETTINGS; entries after it override its fields."""
    out = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        if item == "robust":
            out.update(ROBUST_SETTINGS)
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in RL2AC_FIELDS:
            raise ValueError(f"--rl2ac-settings entry {item!r}: write NAME=VALUE with NAME one of "
                             f"{', '.join(RL2AC_FIELDS)}, or the word robust")
        try:
            v = float(value)
        except ValueError:
            raise ValueError(f"--rl2ac-settings entry {item!r}: {value.strip()!r} is not a number") from None
        if not np.isfinite(v) or v < 0 or (key in ("k0", "gamma0", "k_hat_max") and v == 0):
            raise ValueError(f"--rl2ac-settings entry {item!r}: kappa and lambda0 must be >= 0, "
                             "k0, gamma0 and k_hat_max > 0")
        out[key] = v
    if not out:
        raise ValueError(f"--rl2ac-settings {text!r} names no setting (e.g. kappa=4.5,lambda0=1,k0=5)")
    return out


def run_experiment(exp: Experiment, policy, policy_label: str, args) -> dict:
    out = Path(args.out) / exp.name
    seconds = args.seconds if args.seconds is not None else exp.default_seconds
    t0 = time.perf_counter()
    conditions = exp.conditions()
    if getattr(args, "modes", None):  # --modes: every condition that runs "proposed" runs these
        modes = tuple(m.strip() for m in args.modes.split(",") if m.strip())
        conditions = [dataclasses.replace(c, modes=modes) if "proposed" in c.modes else c for c in conditions]
    if getattr(args, "rl2ac_settings", None):  # --rl2ac-settings: RL2AC's settings everywhere
        override = parse_rl2ac_settings(args.rl2ac_settings)
        conditions = [dataclasses.replace(c, settings=dict(override)) for c in conditions]
    if getattr(args, "only", None):  # --only: keep the named conditions (and their grid points)
        wanted = {n.strip() for n in args.only.split(",") if n.strip()}
        conditions = [c for c in conditions if base_name(c.name) in wanted]
    if getattr(args, "keep_modes", None):  # --keep-modes: only these modes (and their grid points)
        conditions = keep_modes(conditions, [m.strip() for m in args.keep_modes.split(",") if m.strip()])
    fall_height = getattr(args, "fall_height", None)
    groups = sweeps.run(conditions, policy, num_robots=args.num_robots, seconds=seconds,
                        seed=args.seed, variant=args.variant, warmup=min(1.0, seconds / 4),
                        max_batch=getattr(args, "max_batch", 8192),
                        env_overrides=None if fall_height is None else {"fall_height": fall_height})
    rows = [sweeps.summary_row(g) for g in groups]
    wall = time.perf_counter() - t0
    settings = {"seconds": seconds, "num_robots": args.num_robots, "seed": args.seed, "variant": args.variant,
                "only": getattr(args, "only", None), "keep_modes": getattr(args, "keep_modes", None),
                "rl2ac_settings": getattr(args, "rl2ac_settings", None),
                "fall_height": programs.EVAL_FALL_HEIGHT if fall_height is None else fall_height,
                "policy": policy_label, "wall_s": round(wall, 2), "paper": exp.paper, "device": io.device_info()}
    payload = {"experiment": exp.name, "rows": rows, "settings": settings}
    io.write_json(out / "results.json", payload)  # before the report: a report's error loses no rollout
    extra = exp.report(groups, rows, out) or []
    io.write_text(out / "table.md", table_md(exp, rows, settings, extra))
    return payload


def table_md(exp: Experiment, rows, settings: dict, extra=(), note: str = "") -> str:
    """table.md: the experiment's title, its policy, robots, seconds, seed and device line, the
    paper's claim, the results table of `rows` and the report's `extra` lines."""
    rl2ac = settings.get("rl2ac_settings")
    head = (f"Policy: {settings['policy']}. {settings['num_robots']} robots per row, {settings['seconds']:g} s each, "
            f"seed {settings['seed']}, on {io.device_label(settings['device'])}."
            + (f" RL2AC settings {rl2ac} (--rl2ac-settings), not the paper's." if rl2ac else "")
            + (f" {note}" if note else ""))
    md = [f"# {exp.name}: {exp.description}", "", head, "", f"Paper: {exp.paper or '—'}", ""] + table(rows) + list(extra)
    return "\n".join(md) + "\n"
