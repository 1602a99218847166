"""`python -m eval`: run the named experiments and write results, CSVs, plots and a table.

    python -m eval --list
    python -m eval --experiment plant --out results/plant
"""

from __future__ import annotations

import dataclasses
import sys

import tyro

from eval import experiments


@dataclasses.dataclass(frozen=True)
class Args:
    experiment: str = "plant"
    """Experiment name (see --list) or 'all'."""
    list: bool = False
    """List the experiments and exit."""
    out: str = "results"
    """Output directory; each experiment writes into OUT/NAME/."""
    seconds: float = 5.0
    """Simulated seconds per rollout."""


def main(argv=None) -> int:
    args = tyro.cli(Args, args=argv)
    names = sorted(experiments.REGISTRY)
    if args.list:
        for name in names:
            print(f"{name:16s} {experiments.REGISTRY[name].description}")
        return 0
    if args.seconds <= 0:
        print(f"error: --seconds must be > 0 (got {args.seconds})", file=sys.stderr)
        return 2
    todo = names if args.experiment == "all" else [args.experiment]
    unknown = [n for n in todo if n not in experiments.REGISTRY]
    if unknown:
        print(f"error: unknown experiment {unknown[0]!r}; choose one of: {', '.join(names)}, all", file=sys.stderr)
        return 2
    for name in todo:
        experiments.REGISTRY[name].run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
