"""The registry `python -m eval` runs: every experiment by name, its conditions and report or its
own runner. It imports every experiment; only the CLIs (eval/__main__.py, eval/merge.py) and eval/video.py
import it.
"""

from __future__ import annotations

from eval import compensators as compensators_lib
from eval import grids, paper
from eval.runner import Experiment


def _plant(args) -> dict:
    from eval import plant_demo

    return plant_demo.run_demo(args)


def _mechanism(args) -> dict:
    from eval import mechanism

    return mechanism.run(args)


def _tune(args) -> dict:
    from eval import tune

    return tune.main(args)


def _scale(args) -> dict:
    from eval import scale

    return scale.run(args)


REGISTRY: dict[str, Experiment] = {
    e.name: e
    for e in [
        Experiment("plant", "Controller on a toy disturbed plant (no robot, no policy)", run=_plant),
        Experiment("heavy_load", "19 kg payload at [0.5, 0, 0] (Fig. 6-8)", paper.heavy_load, paper._report_heavy,
                   "qualitative: with RL2AC the robot keeps its height and tracks 0.5 m/s much better (Fig. 6b)"),
        Experiment("payload_sweep", "payload -4..15 kg in 1 kg steps at [0.5, 0, 0] (Fig. 10)", paper.payload_sweep,
                   paper._report_payload, "baseline degrades quickly above 5 kg; RL2AC visibly better (Fig. 10)"),
        Experiment("stairs_payload", "0.15 m stairs with 4-17 kg payloads (Fig. 9)", paper.stairs_payload, paper._report_stairs,
                   "largest payload climbed: 11 kg without RL2AC, 14 kg with it", terrain=True),
        Experiment("leg_torque", "[-10.3, 4.82, 5.88] Nm on the RF leg (Fig. 11-14)", paper.leg_torque, paper._report_leg,
                   "baseline falls after 3.7 s; RL2AC walks at about 0.405 m/s"),
        Experiment("lateral_torque", "3 kg held 0.3 m right of the base (Fig. 15-18)", paper.lateral_torque,
                   paper._report_lateral, "baseline drifts right; RL2AC walks straight, gait close to original"),
        Experiment("slow_motion", "commands 0.1-0.3 m/s under a sim-to-real gap (Fig. 19-21)", paper.slow_motion,
                   paper._report_slow, "hardware, command 0.2 m/s: 0.040 (baseline) vs 0.127 m/s (RL2AC)"),
        # 8 s: a robot spawned at its 8 m tile's centre stays on it (4 m at 0.5 m/s); the next
        # tile's noise does not meet this one's at the seam, a step of up to 2x the amplitude
        Experiment("terrains", "six terrains, plane to shrubs, at [0.5, 0, 0] (Fig. 22)", paper.terrains, paper._report_terrains,
                   "21.38% better tracking on average; velocity drop 30.1% (RL2AC) vs 43.4% (baseline)",
                   terrain=True, default_seconds=8.0),
        Experiment("mechanism", "what a - q encodes: tau_e vs J^T F per joint and phase (Fig. 2-3), Eq. (7) fits",
                   run=_mechanism, default_seconds=6.0,
                   paper="qualitative: normalized Kp(a - q) approximates normalized J^T F in stance (Fig. 3)"),
        Experiment("compensators", "every 1 kHz law (RL2AC, its ablations, integral, DOB) under five disturbances, "
                   "each tuned on a grid", compensators_lib.compensators, compensators_lib._report_compensators, "not in the paper",
                   rows_report=True),
        Experiment("gain_sweep", "κ x λ0 x k0 grid under three disturbances (sensitivity, robust default)",
                   grids.gain_sweep, grids._report_gains, "not in the paper"),
        Experiment("leakage_sweep", "κ x λ0 x k0 x leakage σ grid over 10 s, undisturbed and under three disturbances "
                   "(K̂ drift, a robust leaky default)", grids.leakage_sweep, grids._report_leakage, "not in the paper"),
        Experiment("tune", "κ, λ0, k0, Γ0 tuned by gradient of a disturbed rollout (--disturbance), vs the grid "
                   "and the paper on held-out robots", run=_tune, default_seconds=5.0, paper="not in the paper"),
        Experiment("scale", "the paper's settings on every snapshot of one training run (--checkpoints DIR): "
                   "19 kg, 0-15 kg, the RF-leg torque, the lateral dumbbell, 0.2 m/s; Proposed - Baseline paired",
                   run=_scale, paper="not in the paper"),
    ]
}
