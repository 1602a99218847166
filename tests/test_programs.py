"""Tests of eval/batch.py (rows -> one batch) and eval/programs.py (program cache):
the batch's arrays row by row, its one-line errors, and a cache keyed by everything that changes
the program (in_axes, law axes, env config, shapes, steps, record). Nothing here compiles: a
Program's jitted functions are built, not called."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.a1 import constants as c
from envs.a1 import disturbance as D
from eval import batch as batch_lib
from eval import mechanism, programs
from rl2ac_jax import controller as C

CONFIG = programs.eval_config()


@pytest.fixture(scope="module")
def env():
    return programs.env(CONFIG)


def _rows():
    return [batch_lib.Row(0, D.none(), (0.2, 0.0, 0.0), adapt=False, settings={"kappa": 1.2}),
            batch_lib.Row(1, D.payload(3.0), (0.5, 0.1, -0.3), adapt=True, settings={"kappa": 4.5, "k0": 30.0})]


def test_build_stacks_each_rows_settings(env):
    b = batch_lib.build(env, _rows())
    assert b.size == 2
    np.testing.assert_allclose(np.asarray(b.command), [[0.2, 0.0, 0.0], [0.5, 0.1, -0.3]])
    np.testing.assert_array_equal(np.asarray(b.adapt), [0.0, 1.0])
    np.testing.assert_allclose(np.asarray(b.params.kappa), [1.2, 4.5], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(b.params.k0), [float(env.ctrl_params.k0), 30.0], rtol=1e-6)  # missing: env's
    assert b.axes.kappa == 0 and b.axes.lambda0 == 0 and b.axes.kp is None
    np.testing.assert_array_equal(np.asarray(b.tiles), 0)  # flat ground
    trunk = env.ids.trunk_body
    np.testing.assert_allclose(np.asarray(b.model.body_mass)[:, trunk], [c.MASS_TRUNK, c.MASS_TRUNK + 3.0], rtol=1e-6)
    assert b.in_axes.body_mass == 0 and b.in_axes.geom_size is None
    np.testing.assert_allclose(np.asarray(b.disturbance.payload_mass), [0.0, 3.0])


def test_build_one_line_errors(env):
    with pytest.raises(ValueError, match=r"^build: no rows$"):
        batch_lib.build(env, [])
    with pytest.raises(ValueError, match=r"^robot indices must be >= 0 \(got -1\)$"):
        batch_lib.build(env, [dataclasses.replace(_rows()[0], robot=-1)])
    bad = [dataclasses.replace(_rows()[0], settings={"ki": 50.0})]
    with pytest.raises(ValueError, match=r"settings \['ki'\] are not per-robot fields of law 'rl2ac'"):
        batch_lib.build(env, bad)


def test_reset_keys_come_from_seed_and_robot_index_alone(env):
    """Paired robots: a row's key is fold_in(PRNGKey(seed), robot), whatever its group,
    its place in the batch or its neighbours."""
    fold = lambda seed, i: np.asarray(jax.random.fold_in(jax.random.PRNGKey(seed), i))  # noqa: E731
    same = np.asarray(batch_lib.build(env, [dataclasses.replace(r, robot=1) for r in _rows()], seed=5).keys)
    np.testing.assert_array_equal(same, [fold(5, 1), fold(5, 1)])  # robot 1 of group 0 and of group 1
    rows = [dataclasses.replace(r, robot=i) for i, r in enumerate(_rows())]
    two = np.asarray(batch_lib.build(env, rows, seed=5).keys)
    np.testing.assert_array_equal(two, [fold(5, 0), fold(5, 1)])  # robot 1 in the second slot: the same key
    assert not np.array_equal(two[0], two[1])
    other_seed = np.asarray(batch_lib.build(env, rows, seed=6).keys)
    assert not np.array_equal(other_seed[0], two[0]) and not np.array_equal(other_seed[1], two[1])
    np.testing.assert_array_equal(np.asarray(batch_lib.robot_keys(5, [3, 1])), [fold(5, 3), fold(5, 1)])


def test_two_batches_differing_only_in_in_axes_get_different_programs(env):
    b = batch_lib.build(env, _rows())
    shared = jax.tree_util.tree_map(lambda x: None, b.in_axes, is_leaf=lambda x: x is None)  # one model for all
    b_shared = dataclasses.replace(b, in_axes=shared)
    leaves = lambda t: jax.tree_util.tree_leaves(t, is_leaf=lambda x: x is None)  # noqa: E731
    assert leaves(b.in_axes) != leaves(b_shared.in_axes)
    assert programs.shapes_key(b.reset_args()) == programs.shapes_key(b_shared.reset_args())  # same arrays
    a = programs.compiled(CONFIG, b, 3)
    assert programs.compiled(CONFIG, b, 3) is a  # built once
    assert programs.compiled(CONFIG, b_shared, 3) is not a


def test_program_key_has_law_axes_env_config_shapes_steps_and_record(env):
    b = batch_lib.build(env, _rows())
    a = programs.compiled(CONFIG, b, 3)
    no_batched_params = dataclasses.replace(b, axes=C.vmap_axes(b.params))
    assert programs.compiled(CONFIG, no_batched_params, 3) is not a
    for config in (dataclasses.replace(CONFIG, law="rl2ac_ungated"), dataclasses.replace(CONFIG, obs_noise=0.0)):
        assert programs.key(config, b, 3) != programs.key(CONFIG, b, 3)
    bigger = dataclasses.replace(b, keys=jnp.zeros((4, 2), jnp.uint32), command=jnp.zeros((4, 3)))
    assert programs.key(CONFIG, bigger, 3) != programs.key(CONFIG, b, 3)
    assert programs.compiled(CONFIG, b, 4) is not a
    assert programs.compiled(CONFIG, b, 3, mechanism.record) is not a
    assert programs.compiled(CONFIG, b, 3, None) is a  # None: the default record


def test_env_is_built_once_per_config(env):
    assert programs.env(programs.eval_config()) is env
    assert programs.env(mechanism.env_config()) is not env
    assert mechanism.env_config().randomize_actuator is False and CONFIG.randomize_actuator is True
