"""`python -m eval`: run the paper's experiments as batched sweeps; write results, CSVs, plots, tables.

    python -m eval --list
    python -m eval --experiment heavy_load --num-robots 256 --out results
    python -m eval --experiment all --checkpoint checkpoints/rl2ac_a1
    python -m eval --experiment tune --tune-target heavy_load
    python -m eval --experiment compensators --conditions payload_10kg,sim_to_real_0.2

--only and --disturbance are the old names of --conditions and --tune-target; they still work, with
a one-line deprecation warning, and go in the next release.
"""

from __future__ import annotations

import dataclasses
import sys
import warnings
from typing import Optional

import jax
import tyro
from tqdm.auto import tqdm

from eval import experiments, registry, runner, tables
from rl2ac_jax import compile_cache


@dataclasses.dataclass(frozen=True)
class Args:
    experiment: str = "plant"
    """Experiment name (see --list), a comma-separated list, or 'all'."""
    list: bool = False
    """List the experiments and exit."""
    out: str = "results"
    """Output directory; each experiment writes OUT/NAME/."""
    num_robots: Optional[int] = None
    """Robots per (condition, mode); default 256 on a GPU, 8 on the CPU."""
    seconds: Optional[float] = None
    """Simulated seconds per rollout; default: the experiment's (10 s)."""
    checkpoint: Optional[str] = None
    """Policy checkpoint; default the shipped one; 'untrained' for random weights (smoke runs)."""
    checkpoints: Optional[str] = None
    """--experiment scale: a folder of policy folders, the snapshots of one training run (default
    checkpoints/scale; a run's RUN/snapshots/ written by python -m train --snapshot-steps)."""
    seed: int = 0
    max_batch: int = 8192
    """Most robots in one compiled rollout; more run as equal chunks one after the other
    (eval/sweeps.py chunk_size). A GPU with memory to spare may take 16384."""
    variant: str = "diagonal"
    """RL2AC variant: diagonal or full."""
    modes: Optional[str] = None
    """Comma-separated modes for every condition that runs 'proposed' (eval/sweeps.py MODE_SPECS:
    original, baseline, proposed, no_composite, no_forgetting, ungated, full, integral, dob,
    integral_now, dob_now);
    default: each experiment's own."""
    keep_modes: Optional[str] = None
    """Comma-separated modes to keep, with their grid points; the others are not run, e.g.
    --experiment compensators --keep-modes baseline,integral_now (after --modes)."""
    conditions: Optional[str] = None
    """Comma-separated condition names to keep, each with its grid points (the disturbance's name,
    e.g. payload_10kg,sim_to_real_0.2 for compensators); default: all of the experiment's.
    --experiment tune: the experiment's condition to tune on; scale: the experiments to run."""
    only: Optional[str] = None
    """Deprecated: the old name of --conditions."""
    fall_height: Optional[float] = None
    """The height rule of the fall test, m: a robot whose trunk origin sinks below it counts as
    fallen. Default off (eval.programs.EVAL_FALL_HEIGHT): a robot falls when its trunk touches the
    ground or tilts past 1 rad. 0.12 is the training env's rule. Sweeps only."""
    rl2ac_settings: Optional[str] = None
    """RL2AC's settings for every condition instead of the experiment's (the paper's), e.g.
    'kappa=4.5,lambda0=1,k0=5' (fields kappa, lambda0, k0, gamma0; and, not in the paper, k_hat_max,
    the bound on |K_hat|, and sigma, K_hat's leakage in 1/s; unnamed ones take the controller's
    defaults, rl2ac_jax/controller.py Params). The ablation modes' own overrides still apply."""
    tune_target: Optional[str] = None
    """--experiment tune: the experiment to tune on (heavy_load, leg_torque, lateral_torque, slow_motion;
    default heavy_load)."""
    disturbance: Optional[str] = None
    """Deprecated: the old name of --tune-target."""
    tune_steps: int = 30
    """--experiment tune: Adam steps on the settings (each on a fresh batch of robots)."""
    tune_lr: float = 0.1
    """--experiment tune: Adam's learning rate on log(kappa, lambda0, k0, gamma0)."""
    tune_window: int = 0
    """--experiment tune: policy steps per truncated-gradient window (0: the whole rollout)."""
    tune_method: str = "ad"
    """--experiment tune: 'ad' (pathwise gradient, reverse mode) or 'es' (smoothed-loss gradient
    from antithetic forward rollouts)."""
    tune_from: str = "grid"
    """--experiment tune: where the gradient steps start: 'grid' (the grid's best point) or 'paper'
    (the paper's settings). --conditions NAME picks the experiment's condition to tune on (default its
    first that runs RL2AC; slow_motion: 0.2 m/s)."""
    tune_sigma: float = 0.1
    """--experiment tune, es: perturbation scale in log-settings."""
    tune_pairs: int = 8
    """--experiment tune, es: antithetic pairs per gradient step."""


def _error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


# old flag -> (new flag, Args field of the new one); the old ones go in the next release
RENAMED = {"only": ("--conditions", "conditions"), "disturbance": ("--tune-target", "tune_target")}


def _one_line_warning(message, category, filename, lineno, line=None):
    return f"warning: {message}\n"


def _renamed(args: Args) -> Args:
    """Args with each old flag's value under its new name (and the old field, which the runners
    and results.json read, set to the new one's); a FutureWarning per old flag given."""
    for old, (flag, new) in RENAMED.items():
        value = getattr(args, old)
        if value is not None:
            warnings.warn(f"--{old.replace('_', '-')} is deprecated, use {flag} (the old name goes in the next "
                          "release)", FutureWarning, stacklevel=3)
            if getattr(args, new) is None:
                args = dataclasses.replace(args, **{new: value})
    return dataclasses.replace(args, only=args.conditions, disturbance=args.tune_target or "heavy_load",
                               tune_target=args.tune_target or "heavy_load")


def main(argv=None) -> int:
    args = _renamed(tyro.cli(Args, args=argv))
    compile_cache.enable()  # the next sweep at the same shapes loads its programs
    reg = registry.REGISTRY
    names = list(reg)
    if args.list:
        for name in names:
            print(f"{name:16s} {reg[name].description}")
        return 0
    todo = names if args.experiment == "all" else [n.strip() for n in args.experiment.split(",")]
    unknown = [n for n in todo if n not in reg]
    if unknown:
        return _error(f"unknown experiment {unknown[0]!r}; choose from: {', '.join(names)}, all")
    if args.seconds is not None and not args.seconds > 0:
        return _error(f"--seconds must be > 0 (got {args.seconds})")
    if args.num_robots is not None and args.num_robots < 1:
        return _error(f"--num-robots must be >= 1 (got {args.num_robots})")
    if args.max_batch < 1:
        return _error(f"--max-batch must be >= 1 (got {args.max_batch})")
    if args.fall_height is not None and not args.fall_height >= 0:
        return _error(f"--fall-height must be >= 0 m (got {args.fall_height}); 0.12 is the training env's rule")
    if args.variant not in ("diagonal", "full"):
        return _error(f"--variant must be 'diagonal' or 'full' (got {args.variant!r})")
    if args.modes is not None:
        from eval.sweeps import MODES

        modes = [m.strip() for m in args.modes.split(",") if m.strip()]
        bad = [m for m in modes if m not in MODES]
        if bad or not modes:
            return _error(f"unknown mode {bad[0] if bad else args.modes!r}; choose from: {', '.join(MODES)}")
    if args.keep_modes is not None:
        from eval.sweeps import MODES

        keep = [m.strip() for m in args.keep_modes.split(",") if m.strip()]
        bad = [m for m in keep if m not in MODES]
        if bad:
            return _error(f"--keep-modes: unknown mode {bad[0]!r}; choose from: {', '.join(MODES)}")
        for name in todo:
            exp = reg[name]
            if exp.run is not None:
                return _error(f"--keep-modes selects modes of a sweep; {name!r} has none (drop --keep-modes)")
            have = runner.condition_modes(exp) if args.modes is None else \
                list(dict.fromkeys(runner.condition_modes(exp) + modes))
            if not keep or not set(keep) & set(have):
                return _error(f"--keep-modes {args.keep_modes!r}: {name} runs none of them; choose from: {', '.join(have)}")
    if args.tune_method not in ("ad", "es") or not args.tune_sigma > 0 or args.tune_pairs < 1:
        return _error(f"--tune-method must be 'ad' or 'es', --tune-sigma > 0, --tune-pairs >= 1 (got "
                      f"{args.tune_method!r}, {args.tune_sigma}, {args.tune_pairs})")
    if args.tune_from not in ("grid", "paper"):
        return _error(f"--tune-from must be 'grid' or 'paper' (got {args.tune_from!r})")
    if args.tune_steps < 1 or not args.tune_lr > 0 or args.tune_window < 0:
        return _error(f"--tune-steps must be >= 1, --tune-lr > 0, --tune-window >= 0 (got {args.tune_steps}, "
                      f"{args.tune_lr}, {args.tune_window})")
    if args.rl2ac_settings is not None:
        try:
            override = runner.parse_rl2ac_settings(args.rl2ac_settings)
        except ValueError as e:
            return _error(str(e))
        gridded = [n for n in todo if n in runner.GRIDDED or reg[n].run is not None]
        if gridded:
            return _error(f"--rl2ac-settings sets the settings of a sweep's conditions; {gridded[0]!r} chooses its "
                          "own (grid or tuning): drop --rl2ac-settings or that experiment")
        args = dataclasses.replace(args, rl2ac_settings=",".join(f"{k}={v:g}" for k, v in override.items()))
    if args.only is not None:
        wanted = {n.strip() for n in args.only.split(",") if n.strip()}
        for name in todo:
            exp = reg[name]
            if name in ("tune", "scale"):  # tune: its --tune-target's condition; both checked by their module
                continue
            if exp.run is not None:
                return _error(f"--conditions selects conditions of a sweep; {name!r} has none (drop --conditions)")
            have = runner.condition_names(exp)
            if wanted - set(have) or not wanted:
                bad = sorted(wanted - set(have))[0] if wanted - set(have) else args.only
                return _error(f"{name} has no condition {bad!r}; choose from: {', '.join(have)}")
    if args.fall_height is not None:
        own = [n for n in todo if reg[n].run is not None and n != "scale"]  # scale passes it to its rollouts
        if own:
            return _error(f"--fall-height applies to the sweeps; {own[0]!r} runs its own rollouts (drop --fall-height)")
    gpu = jax.default_backend() != "cpu"
    args = dataclasses.replace(args, num_robots=args.num_robots or (256 if gpu else 8))
    sweeps = [n for n in todo if reg[n].run is None]
    loaded = {}  # terrain flag -> (policy, label): each policy loaded once, before any run
    if sweeps:
        from eval import policies
        from rl2ac_jax.checkpoint_io import CheckpointError

        try:
            for terrain in sorted({reg[n].terrain for n in sweeps}):
                loaded[terrain] = policies.resolve(args.checkpoint, terrain)
                note = "" if args.checkpoint else policies.default_checkpoint(terrain)[1]
                if note:
                    print(note, file=sys.stderr)
        except (CheckpointError, FileNotFoundError, ValueError) as e:
            return _error(f"{str(e).splitlines()[0] if str(e) else type(e).__name__} "
                          "(pass --checkpoint PATH, or --checkpoint untrained for a smoke run)")
    for name in tqdm(todo, desc="experiments", disable=len(todo) == 1):
        exp = reg[name]
        if exp.run is not None:
            try:
                exp.run(args)
            except ValueError as e:  # a bad setting or a corrupt progress file: one line, nothing lost
                return _error(str(e).splitlines()[0] if str(e) else type(e).__name__)
            continue
        policy, label = loaded[exp.terrain]
        # through the compatibility module: a test's patch of experiments.run_experiment sees every run
        payload = experiments.run_experiment(exp, policy, label, args)
        print("\n".join(tables.table(payload["rows"])))
        print(f"wrote {args.out}/{name}/ (results.json, CSVs, PNGs, table.md)")
    return 0


if __name__ == "__main__":
    warnings.formatwarning = _one_line_warning
    sys.exit(main())
