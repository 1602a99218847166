"""Test setup: JAX on the CPU, and a compilation cache shared by the tests of one run.

MJX programs take 5-20 s to compile on the CPU (PITFALLS.md); several tests build envs with the
same config, whose step programs are identical, so the persistent cache turns their repeated
compiles into loads.
"""

import os
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")


def _jaxlib_knows(flag: str) -> bool:
    """Whether the installed jaxlib's XLA has the flag `flag` (an XLA_FLAGS entry it does not know
    aborts the process, and flags come and go between releases): its name in the library."""
    import importlib.util
    import mmap
    import pathlib

    spec = importlib.util.find_spec("jaxlib")
    if spec is None or not spec.submodule_search_locations:
        return False
    for lib in sorted(pathlib.Path(next(iter(spec.submodule_search_locations))).glob("*.so")):
        with open(lib, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
            if m.find(flag.encode()) >= 0:
                return True
    return False


# The tests' programs run a few policy steps, so compile time is what counts. A 4-robot, 5-step
# RL2AC sweep's first call, 2 cores, compile cache off (benchmarks/compile_flags.py): LLVM at -O0
# instead of XLA's -O2, 23.2 s against 28.8 s (benchmarks/results/env_step/compile_flags_cpu_2026-12-23.json);
# then XLA's loop emitters instead of its fusion emitters (xla_cpu_use_fusion_emitters=false),
# 12.7 and 14.1 s against 18.7 and 19.8 s, 41% less CPU, the run itself as fast
# (benchmarks/results/env_step/compile_flags_fusion_emitters_cpu_2026-12-23.json); mean v_x equal
# to 1e-6 under each.
_FLAGS = {"xla_backend_optimization_level": "0", "xla_cpu_use_fusion_emitters": "false"}
_set = os.environ.get("XLA_FLAGS", "")
for _name, _value in _FLAGS.items():
    if _name not in _set and (_name == "xla_backend_optimization_level" or _jaxlib_knows(_name)):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --{_name}={_value}").strip()

import jax  # noqa: E402

from rl2ac_jax import compile_cache  # noqa: E402

# the suite's own cache, chosen as the CLIs choose theirs (RL2AC_JAX_CACHE: a path, or off), by
# default in the temp folder; set in the environment, so the CLIs run in subprocesses share it
os.environ.setdefault(compile_cache.ENV_VAR, os.path.join(tempfile.gettempdir(), "rl2ac_jax_cache"))
compile_cache.enable()
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


import gc  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_programs():
    """After each test module: drop the in-memory compiled programs (JAX's caches and
    eval.programs'), so a run of 300+ tests does not keep every MJX executable resident on a
    24 GB CI machine; the persistent cache above turns a later recompile into a load. (A full
    run without this segfaulted inside XLA's executable serialisation in tests/test_tune.py,
    while that test alone passed.)"""
    yield
    import sys

    programs = sys.modules.get("eval.programs")
    if programs is not None and hasattr(programs, "_PROGRAMS"):
        programs._PROGRAMS.clear()
    jax.clear_caches()
    gc.collect()


# Every sweep of the tests runs its robots in chunks of SWEEP_CHUNK (eval/sweeps.py MIN_CHUNK;
# the CLI tests pass --max-batch SWEEP_CHUNK), so one compiled program per law and terrain serves
# every test and experiment; SWEEP_SECONDS (5 policy steps) is the one horizon of those tests.
SWEEP_CHUNK = 32
SWEEP_SECONDS = 0.1


@pytest.fixture(autouse=True, scope="session")
def _one_sweep_batch_shape():
    from eval import sweeps

    sweeps.MIN_CHUNK = SWEEP_CHUNK
    yield
    sweeps.MIN_CHUNK = 1


@pytest.fixture(scope="session")
def sweep_policy():
    """The untrained policy (eval/policies.py), built once for every test that only needs *a* policy."""
    from eval import policies

    return jax.jit(policies.untrained_policy)(jax.random.PRNGKey(0))


# Seconds each group of tests took in a cold run on the 2-core machine (pytest --durations=0,
# 2026-12-24; docs/performance.md, "The test suite on 2 CPU cores"). A group is a file (its module fixtures built once, on one
# worker), or a slow test split off its file so the two workers end together; the slowest groups
# go first. Groups not named here count as quick.
SPLIT = {"test_tune.py::test_tune_experiment_end_to_end": "test_tune.py:end_to_end"}
# files that run the same compiled programs, kept on one worker one after the other (the second
# loads the first's from the compilation cache instead of compiling them at the same time)
SHARED = {"test_laws.py": "test_sweep_modes.py"}
GROUP_SECONDS = {
    "test_eval.py": 100, "test_sweep_modes.py": 86, "test_tune.py": 82, "test_env.py": 76, "test_reliability.py": 69,
    "test_train.py": 62, "test_env_rules.py": 55, "test_tune.py:end_to_end": 51, "test_mechanism.py": 42,
    "test_multidevice.py": 37, "test_terrain.py": 35, "test_numpy_runtime.py": 35, "test_video.py": 20,
    "test_scale.py": 20, "test_rollout_alive.py": 20, "test_module_imports.py": 17, "test_divergence.py": 16,
    "test_walk_eval.py": 14, "test_a1_model.py": 13, "test_train_direction.py": 12, "test_cenet.py": 10,
    "test_ship.py": 9, "test_policy.py": 9, "test_install.py": 9,
}


def _group(item) -> str:
    test = f"{item.path.name}::{item.originalname}"
    return SPLIT.get(test, SHARED.get(item.path.name, item.path.name))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    """Each test into its group (xdist --dist loadgroup), the slowest groups first (stable: a
    file's tests keep their order)."""
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
    items.sort(key=lambda item: -GROUP_SECONDS.get(_group(item), 0))
