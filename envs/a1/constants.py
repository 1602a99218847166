"""Named constants of the Unitree A1 model (envs/a1/xmls/a1.xml) and its PD loop.

Joint order everywhere: FR, FL, RR, RL x (hip, thigh, calf).
"""

from pathlib import Path

import numpy as np

# Legs in joint order (legged_gym A1 / Unitree naming).
LEG_NAMES = ("FR", "FL", "RR", "RL")
# The 12 actuated joints, in the order of qpos[7:19], qvel[6:18] and the 12 motors.
JOINT_NAMES = tuple(f"{leg}_{part}_joint" for leg in LEG_NAMES for part in ("hip", "thigh", "calf"))
# Leg index of each joint, [12].
JOINT_LEG = np.repeat(np.arange(4), 3)
# Foot sphere geoms (radius 0.02 m at the calf end, URDF FR_foot etc.).
FOOT_GEOMS = tuple(f"{leg}_foot" for leg in LEG_NAMES)
# Knee sphere geoms (at the calf body origin = knee joint): with the feet, the only geoms that
# collide (with the floor), so a folding leg props the robot up instead of sinking through.
KNEE_GEOMS = tuple(f"{leg}_knee" for leg in LEG_NAMES)
KNEE_RADIUS = 0.025  # m, about the A1's knee housing
# Trunk collision box half-extents, m (URDF trunk box 0.267 x 0.194 x 0.114): trunk contact with
# the ground is detected from its corners (a fall; the episode ends), not simulated.
TRUNK_HALF_EXTENTS = (0.1335, 0.097, 0.057)
# Calf bodies; their origin is the knee joint (used for knee height in fall detection).
CALF_BODIES = tuple(f"{leg}_calf" for leg in LEG_NAMES)
TRUNK_BODY = "trunk"
FLOOR_GEOM = "floor"
IMU_SITE = "imu"
HOME_KEYFRAME = "home"

# Default joint angles [12], rad: legged_gym A1 default_joint_angles (a1_config.py).
Q_DEFAULT = np.array(
    [-0.1, 0.8, -1.5,  # FR
     0.1, 0.8, -1.5,   # FL
     -0.1, 1.0, -1.5,  # RR
     0.1, 1.0, -1.5],  # RL
    dtype=np.float64,
)
# Joint ranges, rad: Unitree A1 URDF (legged_gym resources/robots/a1/urdf/a1.urdf).
HIP_RANGE = (-0.802851455917, 0.802851455917)
THIGH_RANGE = (-1.0471975512, 4.18879020479)
CALF_RANGE = (-2.69653369433, -0.916297857297)

# Motor torque limit, Nm, every joint: Unitree's own A1 MJCF (ctrlrange -33.5 33.5).
TORQUE_LIMIT = 33.5
# PD gains. legged_gym's A1 config has Kp 20, Kd 0.5 (control.stiffness / damping); with Table II's
# Kp and motor-strength factors (down to 0.9 x 0.9) and +2 kg, Kp 20 buckles the randomized A1's
# legs under random actions (10 of 32 robots buckled at Kp 20, 4 at 22, none at 25-35) and
# the 20-Kp env did not train. Kp 30 puts the randomized floor (30 x 0.81 = 24.3) at the measured
# edge of 25; Kd 0.75 keeps legged_gym's ratio alpha = Kp / Kd = 40 (RL2AC's Eq. 10 uses alpha).
KP = 30.0
KD = 0.75
# legged_gym's A1 gains, kept for ablations (EnvConfig(kp=KP_LEGGED_GYM, kd=KD_LEGGED_GYM)).
KP_LEGGED_GYM = 20.0
KD_LEGGED_GYM = 0.5
# Action scale: legged_gym A1 config (control.action_scale = 0.25), q_des = Q_DEFAULT + 0.25 a.
ACTION_SCALE = 0.25

# Link masses, kg: A1 URDF (legged_gym); the URDF's 1 g imu_link is left out of the MJCF.
MASS_TRUNK = 4.713
MASS_HIP = 0.696
MASS_THIGH = 1.013
MASS_CALF = 0.166
MASS_FOOT = 0.06
# Total mass, kg: 4.713 + 4 * (0.696 + 1.013 + 0.166 + 0.06) = 12.453.
MASS_TOTAL = MASS_TRUNK + 4 * (MASS_HIP + MASS_THIGH + MASS_CALF + MASS_FOOT)
# Foot sphere radius, m: A1 URDF foot collision sphere.
FOOT_RADIUS = 0.02
# Trunk height of the "home" keyframe, m: lowest (front) feet just touch the floor at Q_DEFAULT
# with the trunk level (rear feet are 8.7 mm up and settle within ~0.1 s).
HOME_HEIGHT = 0.3024
# Simulation step, s (a1.xml <option timestep>), and substeps per 50 Hz policy step: the
# paper's 1 kHz adaptive loop runs once per substep.
SIM_DT = 0.001
N_SUBSTEPS = 20

XML_PATH = Path(__file__).resolve().parent / "xmls" / "a1.xml"


def xml_path() -> Path:
    """Absolute path of the A1 MJCF."""
    return XML_PATH


# The alternative 1 kHz laws' settings on the A1 (rl2ac_jax/integral.py, dob.py): the
# starting points of the compensators experiment's gain grids, not tuned values.
INTEGRAL_KI = 100.0  # Nm / (rad s): integral time Kp / Ki = 0.3 s at Kp 30
INTEGRAL_TAU_MAX = 10.0  # Nm: anti-windup bound of the integral term
# rad/s: the observer's low-pass (0.8 Hz). 30 until 2026-12-21; over the compensators study's
# grid (5-80 rad/s) 5 walks fastest undisturbed and under the hip-mirrored leg torque, the
# dumbbell and the sim-to-real gap, about as 30 under 10 kg; under the paper's RF torque the fast
# cut-offs save more robots (RESULTS.md, "The DOB's default").
DOB_CUTOFF = 5.0
DOB_D_MAX = 15.0  # Nm: bound of the estimate
