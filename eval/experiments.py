"""The names eval/experiments.py had, for the scripts and tests that import them from here.

The experiments moved by job: eval/conditions.py (the disturbances, constants and grid points),
eval/paper.py (the paper's experiments and their reports), eval/grids.py (gain_sweep,
leakage_sweep), eval/compensators.py, eval/tables.py, eval/runner.py (Experiment,
run_experiment) and eval/registry.py (REGISTRY). New code imports those modules.
"""

from __future__ import annotations

from eval.compensators import (LAW_FAMILIES, _grid_rows, _law_winners, _report_compensators,  # noqa: F401
                               _undisturbed_price, compensators)
from eval.conditions import (COMPENSATOR_DISTURBANCES, COMPENSATOR_MODES, DT, FAST_START,  # noqa: F401
                             FAST_START_19KG, FIG22_ORDER, GAIN_DISTURBANCES, GRID_CUTOFF, GRID_INERTIA_SCALE,
                             GRID_K0, GRID_K0_LEAK, GRID_KAPPA, GRID_KAPPA_LEAK, GRID_KI, GRID_LAMBDA0,
                             GRID_LAMBDA0_LEAK, GRID_SIGMA, GRID_START, GRID_SWING_LEAK, GRID_TAU_I, INTEGRAL_LAWS,
                             LEAK_DISTURBANCES, LEG_TORQUE_ONSET, PAPER_SETTINGS, RF_TORQUE_HIP_MIRRORED,
                             ROBUST_SETTINGS, SLOW_COMMANDS, STAIRS, gamma0)
from eval.grids import _report_gains, _report_leakage, gain_sweep, leakage_sweep  # noqa: F401
from eval.paper import (_largest_climbed, _nominal, _report_heavy, _report_lateral, _report_leg,  # noqa: F401
                        _report_payload, _report_slow, _report_stairs, _report_terrains, heavy_load,
                        lateral_torque, leg_torque, payload_sweep, slow_motion, stairs_payload, terrains)
from eval.registry import REGISTRY, _mechanism, _plant, _scale, _tune  # noqa: F401
from eval.runner import (GRIDDED, RL2AC_FIELDS, Experiment, condition_modes, condition_names,  # noqa: F401
                         keep_modes, parse_rl2ac_settings, run_experiment)
from eval.tables import _csv_rows, _csv_traces, _fmt, table  # noqa: F401
