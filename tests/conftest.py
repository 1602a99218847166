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
