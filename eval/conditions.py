"""The one table of the experiments' disturbances, their constants and grids, and grid points.

Every experiment (eval/paper.py, eval/grids.py, eval/compensators.py) and every tool beside them
(eval/mechanism.py, eval/sim2sim.py, eval/tune/) takes its disturbances and constants from here;
this module imports only envs/ and rl2ac_jax/ (and numpy), so nothing in eval/ imports back up the chain.

A grid point (`GridPoint`) is a disturbance's name and the point's coordinates in order, e.g.
GridPoint("payload_10kg", (("kappa", 1.2), ("lambda0", 1.0), ("k0", 200.0), ("start", "fast")));
`GridPoint.name` writes the condition name results.json carries ("payload_10kg|k1.2|l1.0|k0200.0|fast")
and `GridPoint.of` reads the disturbance and the law back from one: the one place the names'
format lives. A grid itself is a Condition's {axis: values} (eval/sweeps.py), spanned by
eval/grid_axes.py, which names each point by its GridPoint.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from envs.a1 import disturbance as disturbance_lib
from rl2ac_jax import laws
from rl2ac_jax.controller import PAPER_SETTINGS, ROBUST_SETTINGS  # noqa: F401  (re-exported)

DT = 0.02  # s: the policy step (50 Hz) of every experiment's traces and plots
FORWARD = (0.5, 0.0, 0.0)  # the paper's command [0.5, 0, 0] m/s

# The RF torque with its hip part mirrored (+10.3 Nm): the 12.3M policy walks under it and falls under
# the torque as written; the paper-scale policy the other way round (RESULTS.md, leg_torque).
RF_TORQUE_HIP_MIRRORED = (-disturbance_lib.RF_LEG_TORQUE[0],) + tuple(disturbance_lib.RF_LEG_TORQUE[1:])
LEG_TORQUE_ONSET = 1.0  # s: leg_torque's "rf_torque_from_1s"

# name: (disturbance, the PAPER_SETTINGS key of the paper's RL2AC settings for it). The one table:
# the sweeps, the mechanism study, sim2sim and tune name their disturbances from it.
DISTURBANCES = {
    "none": (disturbance_lib.none(), "heavy_load"),
    "payload_19kg": (disturbance_lib.payload(19.0), "heavy_load"),  # Fig. 6-8
    "payload_10kg": (disturbance_lib.payload(10.0), "heavy_load"),  # within the policy's margin (Fig. 10)
    "rf_torque": (disturbance_lib.leg_torque("FR"), "leg_torque"),  # Fig. 11-14
    # leg_torque's "rf_torque_hip_mirrored": the torque with its hip part mirrored
    "rf_torque_hip_mirrored": (disturbance_lib.leg_torque("FR", RF_TORQUE_HIP_MIRRORED), "leg_torque"),
    # "a 3 kg dumbbell on the right side of the shelf about 0.3 m away from its base origin" (Fig. 15-18)
    "dumbbell_3kg_right": (disturbance_lib.payload(3.0, (0.0, -0.3, 0.0)), "lateral_torque"),
    "sim_to_real": (disturbance_lib.sim_to_real(), "slow_motion"),  # Fig. 19-21
}


def disturbance(name: str):
    """The table's disturbance `name`."""
    return DISTURBANCES[name][0]


def paper_settings(name: str) -> dict:
    """The paper's RL2AC settings for the table's disturbance `name` (a fresh dict)."""
    return dict(PAPER_SETTINGS[DISTURBANCES[name][1]])


# ---- heavy_load's fast start -----------------------------------------------------------------------

FAST_START = 0.98  # Γ0 / k0 of a fast start (Eq. 14 needs ‖Γ0‖ < k0)
FAST_START_19KG = dict(k0=200.0, gamma0=FAST_START * 200.0)  # RL2AC's bound and Γ(0): 200, 196

# ---- the paper's sweeps ----------------------------------------------------------------------------

STAIRS = ("stairs", "stairs_up", -1)  # the grid's hardest stairs tile: 0.15 m steps (Fig. 9)
FIG22_ORDER = ("plane", "lawn", "sand", "mound", "cobbles", "shrubs")
SLOW_COMMANDS = np.round(np.arange(0.10, 0.30 + 1e-9, 0.02), 2)  # m/s (Fig. 21)

# ---- gain_sweep: κ × λ0 × k0 × Γ0 start -----------------------------------------------------------

GRID_KAPPA = (0.0, 1.2, 4.5, 10.0, 25.0)
GRID_LAMBDA0 = (0.3, 1.0, 3.0)
GRID_K0 = (5.0, 20.0, 50.0, 200.0)
GRID_START = ("slow", "fast")  # Γ0 = 1, or FAST_START k0 (gamma0())


def gamma0(k0: float, start: str) -> float:
    """Γ0 of a grid point: "slow", the paper's implicit Γ(0) = 1 (K̂ then rises over about a second
    under 19 kg); "fast", just below the bound k0 (Eq. 14 needs ‖Γ0‖ < k0), so adaptation runs near
    full rate from the first substep (studies/heavy_load_fast_start.py)."""
    if start == "slow":
        return min(1.0, 0.5 * k0)
    if start == "fast":
        return FAST_START * k0
    raise ValueError(f"start={start!r}: must be one of {GRID_START}")


def _walk(name: str, command=FORWARD):
    return (disturbance(name), command)


GAIN_DISTURBANCES = {  # name: (disturbance, command)
    "payload_10kg": _walk("payload_10kg"),
    "payload_19kg": _walk("payload_19kg"),  # survivable with a fast start only
    "rf_torque": _walk("rf_torque"),
    "dumbbell_3kg_right": _walk("dumbbell_3kg_right"),
    "sim_to_real_0.2": _walk("sim_to_real", (0.2, 0.0, 0.0)),
}

# ---- leakage_sweep: κ × λ0 × k0 × σ ---------------------------------------------------------------

# The undisturbed robot first: a compensator that drifts with nothing to compensate costs a user
# every run; then three disturbances the shipped policy survives with PD (19 kg and the RF torque
# need a fast start or nothing helps; gain_sweep and k_hat_drift cover them).
LEAK_DISTURBANCES = {"none": _walk("none"),
                     **{k: GAIN_DISTURBANCES[k] for k in ("payload_10kg", "dumbbell_3kg_right", "sim_to_real_0.2")}}
GRID_KAPPA_LEAK = (1.2, 4.5, 10.0)  # the paper's κ values (PAPER_SETTINGS)
GRID_K0_LEAK = (5.0, 20.0)
GRID_SIGMA = (0.0, 0.3, 1.0, 3.0)  # 1/s; 0 is the paper's law
GRID_LAMBDA0_LEAK = (1.0, 3.0)  # the paper's two λ0 values

# ---- compensators: every law, each on its grid ------------------------------------------------------

COMPENSATOR_DISTURBANCES = {  # name: (disturbance, command, the paper's RL2AC settings for it)
    name: _walk(name) + (DISTURBANCES[name][1],)
    for name in ("payload_19kg", "payload_10kg", "rf_torque", "rf_torque_hip_mirrored", "dumbbell_3kg_right")
}
COMPENSATOR_DISTURBANCES["sim_to_real_0.2"] = _walk("sim_to_real", (0.2, 0.0, 0.0)) + ("slow_motion",)
COMPENSATOR_MODES = ("baseline", "proposed", "no_composite", "no_forgetting", "ungated", "integral", "integral_now",
                     "dob")
# The integral law referenced to the CENet's q_r (20 ms ahead) and to its reference for now
# (rl2ac_jax/reference.py), each over the same Ki x tau_i,max grid.
INTEGRAL_LAWS = ("integral", "integral_now")
GRID_KI = (25.0, 50.0, 100.0, 200.0, 400.0)  # Nm / (rad s)
GRID_TAU_I = (5.0, 15.0)  # Nm
# 1/s: the integral held in swing (0) and integral_now's default decay (rl2ac_jax/laws.py)
GRID_SWING_LEAK = {"integral": (0.0,), "integral_now": (0.0, laws.INTEGRAL_NOW_SWING_LEAK)}
GRID_CUTOFF = (5.0, 10.0, 20.0, 40.0, 80.0)  # rad/s
# DOB's J_n x: 1 (the mass-matrix diagonal) and 0 (no acceleration term: no stance damping w_c J_n,
# rl2ac_jax/dob.py; RESULTS.md "What slows the DOB")
GRID_INERTIA_SCALE = (1.0, 0.0)

# ---- grid points -----------------------------------------------------------------------------------

SEP = "|"
# How a coordinate reads in a condition name: the axis's prefix before its value, or a function of
# the value. An axis not listed reads "<axis><value:g>". "law", "start" and "variant" are bare words;
# "tag" is a word read back by GridPoint.of, written as it was.
TAGS = {
    "law": str, "start": str, "variant": str, "tag": str,
    "kappa": "k{}", "lambda0": "l{}", "k0": "k0{}", "sigma": "s{}",
    "ki": "ki{}", "tau_i_max": "t{}", "swing_leak": "leak{:g}", "cutoff": "wc{}", "inertia_scale": "j{:g}",
}
LAWS = ("pd", "rl2ac", "integral", "integral_now", "dob")  # the grid points' law words (compensators)


def _tag(axis: str, value) -> str:
    fmt = TAGS.get(axis)
    if fmt is None:
        return f"{axis}{value:g}" if isinstance(value, float) else f"{axis}{value}"
    return fmt(value) if callable(fmt) else fmt.format(value)


@dataclasses.dataclass(frozen=True)
class GridPoint:
    """A condition's place in its experiment's grid: the disturbance's name and its coordinates
    ((axis, value), ...) in the order the name writes them; no coordinates: the disturbance's
    default condition."""

    base: str
    coords: tuple = ()

    @property
    def name(self) -> str:
        """The condition's name, as results.json carries it."""
        return SEP.join((self.base,) + tuple(_tag(a, v) for a, v in self.coords))

    @property
    def law(self) -> Optional[str]:
        """The point's law word ("pd", "rl2ac", ...; compensators), or None."""
        return dict(self.coords).get("law")

    @property
    def robust(self) -> bool:
        """The leaky one-for-all RL2AC point (ROBUST_SETTINGS) of the compensators."""
        return dict(self.coords).get("variant") == "robust"

    def on(self, base: str) -> "GridPoint":
        """The same point on another disturbance (e.g. the undisturbed robot's twin)."""
        return dataclasses.replace(self, base=base)

    @classmethod
    def of(cls, name: str) -> "GridPoint":
        """The point a condition name writes, as far as its words tell: the disturbance's name, and
        the law or "robust" where a word is one; other coordinates come back as ("tag", word)."""
        base, *words = name.split(SEP)
        coords = []
        for i, w in enumerate(words):
            if i == 0 and w in LAWS:
                coords.append(("law", w))
            elif w == "robust":
                coords.append(("variant", w))
            else:
                coords.append(("tag", w))
        return cls(base, tuple(coords))


def base_name(name: str) -> str:
    """The disturbance a condition name belongs to (its grid point's base)."""
    return GridPoint.of(name).base
