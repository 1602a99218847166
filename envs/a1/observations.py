"""The A1's observations (Section V-A; legged_gym's scales and noise), pure functions of the state.

Observations (Section V-A), `state.obs` is a dict:
- "state" [45]: o_t = [omega * 0.25, projected gravity, command * (2, 2, 0.25), q - q_default,
  qd * 0.05, a_{t-1}], with legged_gym's uniform noise (scales below) times EnvConfig.obs_noise;
- "history" [225]: o_t, o_{t-1}, ..., o_{t-4} flattened, newest first (H = 5, for the CENet);
- "privileged" [3 + 3 + 187]: true body-frame base velocity v_t, the disturbance force on the
  body d_t (N, world frame), the height scan h_t (terrain height at 17 x 11 points around the
  base relative to the ground under the base: zeros on flat ground; see `height_scan`);
- "velocity" [3]: v_t, the CENet's velocity target;
- "q" [12]: true q - q_default, the CENet's q_r target (use the NEXT observation's, masked where
  done: the env auto-resets, so after a done step the observation is the new episode's).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs.a1 import model as a1_model

OBS_SIZE = 45
HISTORY = 5  # H, Section V-A / DreamWaQ
# legged_gym's observation scales and noise (noise in the unscaled unit, times the scale).
OBS_SCALE_ANG_VEL = 0.25
OBS_SCALE_DOF_VEL = 0.05
COMMAND_SCALE = (2.0, 2.0, 0.25)
NOISE_ANG_VEL = 0.2
NOISE_GRAVITY = 0.05
NOISE_DOF_POS = 0.01
NOISE_DOF_VEL = 1.5
# The critic's height scan: legged_gym's 17 x 11 = 187 points.
SCAN_X = np.linspace(-0.8, 0.8, 17)
SCAN_Y = np.linspace(-0.5, 0.5, 11)
NUM_SCAN = SCAN_X.size * SCAN_Y.size
PRIVILEGED_SIZE = 3 + 3 + NUM_SCAN


def noise_scale() -> jax.Array:
    """[45] legged_gym's uniform noise amplitude per entry of o_t (times EnvConfig.obs_noise)."""
    return jnp.concatenate(
        [
            jnp.full(3, NOISE_ANG_VEL * OBS_SCALE_ANG_VEL),
            jnp.full(3, NOISE_GRAVITY),
            jnp.zeros(3),
            jnp.full(12, NOISE_DOF_POS),
            jnp.full(12, NOISE_DOF_VEL * OBS_SCALE_DOF_VEL),
            jnp.zeros(12),
        ]
    )


def policy_obs(qpos, qvel, command, last_act, q_default) -> jax.Array:
    """o_t [45] without noise: qpos [19], qvel [18], command [3], last_act [12], q_default [12]."""
    gravity = a1_model.quat_rotate_inv(qpos[3:7], jnp.array([0.0, 0.0, -1.0]))
    return jnp.concatenate(
        [
            qvel[3:6] * OBS_SCALE_ANG_VEL,  # free joint: body-frame angular velocity
            gravity,
            command * jnp.asarray(COMMAND_SCALE),
            qpos[7:19] - q_default,
            qvel[6:18] * OBS_SCALE_DOF_VEL,
            last_act,
        ]
    )


def observation(qpos, qvel, history, push_force, scan, q_default) -> dict:
    """state.obs: history [H, 45] (newest first), push_force [3] (d_t), scan [187] (h_t)."""
    v_body = a1_model.quat_rotate_inv(qpos[3:7], qvel[0:3])
    return {
        "state": history[0],
        "history": history.reshape(-1),
        "privileged": jnp.concatenate([v_body, push_force, scan]),
        "velocity": v_body,
        "q": qpos[7:19] - q_default,
    }
