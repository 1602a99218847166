"""Test setup: JAX on the CPU, and a compilation cache shared by the tests of one run.

MJX programs take 5-20 s to compile on the CPU (PITFALLS.md); several tests build envs with the
same config, whose step programs are identical, so the persistent cache turns their repeated
compiles into loads.
"""

import os
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_compilation_cache_dir", os.environ.get("RL2AC_JAX_CACHE", os.path.join(tempfile.gettempdir(), "rl2ac_jax_cache")))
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
