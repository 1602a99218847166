"""eval/rollout.py's `alive`: a fall ends a robot's run, walking off its terrain tile does not.

Without auto_reset (every eval) a robot that leaves its tile's square gets done = 1 as a
truncation and walks on; the sweeps once counted it as fallen (terrains at 10 s: half the robots
"fell" 4 m out, on a plane).
"""

import jax
import jax.numpy as jnp
import numpy as np

from envs.a1.env import A1Env, VmapEnv
from eval import policies
from eval.rollout import make_rollout

QUIET = dict(randomize_actuator=False, obs_noise=0.0, init_joint_noise=0.0)


def test_leaving_the_tile_is_not_a_fall_but_tipping_over_is():
    env = A1Env(law="rl2ac", terrain="rough", terrain_levels=1, auto_reset=False, episode_length=10**9, **QUIET)
    venv = VmapEnv(env)
    state = jax.jit(venv.reset)(jax.random.split(jax.random.PRNGKey(0), 3))
    qpos = state.pipeline_state.qpos  # [3, 19]; level 0 of "rough" is flat, so is the border
    centre = env.terrain.centres()[0, 0]
    qpos = qpos.at[0, 0:2].set(jnp.asarray(centre + np.array([env.terrain.tile_size / 2 + 0.2, 0.0])))
    qpos = qpos.at[1, 3:7].set(jnp.array([0.0, 1.0, 0.0, 0.0]))  # robot 1 upside down
    state = state.replace(pipeline_state=state.pipeline_state.replace(qpos=qpos))
    policy = policies.untrained_policy(jax.random.PRNGKey(1))
    final, rec = make_rollout(env, None, 3)(policy, env.mjx_model, state)
    done, off = np.asarray(final.done), np.asarray(final.info["off_tile"])
    np.testing.assert_array_equal(done, [1, 1, 0])  # the env flags both ...
    np.testing.assert_array_equal(off, [1, 0, 0])  # ... robot 0 as off its tile
    alive = np.asarray(rec.alive)  # [3 steps, 3 robots]
    np.testing.assert_array_equal(alive[:, 0], 1)  # off the tile, standing: alive
    np.testing.assert_array_equal(alive[:, 1], 0)  # upside down: fallen from the first step
    np.testing.assert_array_equal(alive[:, 2], 1)
