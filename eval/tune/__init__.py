"""`python -m eval --experiment tune --tune-target heavy_load`: RL2AC's settings tuned by gradient.

The paper hand-tunes kappa, lambda0 and k0 per experiment (Sections VI-VII); here they
and Gamma0 are tuned on one disturbance by Adam on the gradient of a disturbed rollout
(eval/tune/loss.py), and compared on held-out robots with two other ways of choosing them:

1. **gradient**: `steps` Adam steps on theta = log(kappa, lambda0, k0, gamma0), from the grid's
   best point (`start="grid"`, the default) or from the paper's settings (`"paper"`: under 19 kg
   every robot falls there within 0.3 s, and the gradient is about 1e-5, a plateau); every step
   draws a fresh batch of training robots (initial states, Table II actuator factors), so the
   gradient is averaged over robots and over steps. The gradient is the pathwise one
   (`--tune-method ad`, reverse mode through the rollout) or that of the loss smoothed over theta
   (`es`: antithetic perturbations, forward rollouts only), which contact's jumps in the loss do
   not fool (eval/tune_loss.py; studies/tune_reliability.py).
2. **grid**: the gain sweep's kappa x lambda0 x k0 x Gamma0 grid (eval/grids.py), each point scored
   by the same loss, forward only, on the first step's training robots; the lowest wins. The
   points run as one program, vmapped in batches of about GRID_ROBOTS robots (`lax.map`).
3. **paper**: the paper's settings for that disturbance.

Adam's iterates (the start, each step's settings, the last) are then scored on one fixed batch of
validation robots (seed + VALIDATION_SEED_OFFSET): each step's training loss is measured on that
step's own robots, so a falling curve there can be the batches' luck, and a pathwise gradient
that cannot see falls (contact's jumps) can walk away from a good start. "tuned" is Adam's last
iterate, "selected" the validation's lowest among the iterates that beat the start by more than
the validation robots' noise (`select_iterate`: a paired, one-sided test per robot, Bonferroni
over the iterates); the start if none does. The lowest of a couple of dozen noisy scores is
partly luck: on one H100 at 256 robots x 5 s, the unguarded lowest under the RF hip torque was
4% below the start on the validation robots and 0.03 m/s slower on held-out ones
(benchmarks/RESULTS.md, "The decision").

The held-out comparison runs the four settings (and PD, "baseline") as one sweep
(eval/sweeps.py) with another seed: mean v_x with its 95% CI, fall rate, tracking error. The
cost of each way is the wall time of its rollouts on this machine.

Writes OUT/tune_<disturbance>[_<condition> with --only][_es with --tune-method es]/results.json,
learning_curve.png and table.md. progress.json there holds the grid's scores and the optimiser's
state after every gradient step (written atomically): the same command, rerun after an
interruption (a device call's time limit), resumes from it.

The package, one job per module: `loss` (the differentiable rollout loss), `config` (TuneConfig
and the constants), `gradient` (Adam steps), `grid` (the grid scored in one program), `select`
(which iterate to keep; the held-out sweep), `report` (table and plot), `run` (the experiment).
"""

from eval.tune import loss  # noqa: F401
from eval.tune.config import (ES_STREAM, GRID_ROBOTS, HELD_OUT_SEED_OFFSET, SELECT_ALPHA, START_FLOOR,  # noqa: F401
                              START_FROM, TUNE_DISTURBANCES, VALIDATION_SEED_OFFSET, TuneConfig)
from eval.tune.gradient import _batch, _timed, gradient_tuning, positive_start  # noqa: F401
from eval.tune.grid import grid_points, grid_tuning, score_points  # noqa: F401
from eval.tune.report import plot_curve, report  # noqa: F401
from eval.tune.run import _load_progress, main, run  # noqa: F401
from eval.tune.select import held_out, select_iterate, validate_iterates  # noqa: F401
