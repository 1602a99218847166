"""`python -m benchmarks.walk ...` runs `python -m eval.walk ...` (eval/walk.py: the walking
figures of a flat-ground policy and the walking criteria)."""

import tyro

from eval.walk import *  # noqa: F401,F403
from eval.walk import Args, main

if __name__ == "__main__":
    main(tyro.cli(Args))
