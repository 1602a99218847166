"""`python -m benchmarks.terrain_walk ...` runs `python -m eval.terrain_walk ...`
(eval/terrain_walk.py: the terrain figures of a rough-terrain policy)."""

import tyro

from eval.terrain_walk import *  # noqa: F401,F403
from eval.terrain_walk import Args, main

if __name__ == "__main__":
    main(tyro.cli(Args))
