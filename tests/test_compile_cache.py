"""rl2ac_jax/compile_cache.py: where the command-line tools' persistent compilation cache goes,
and that a program compiled with it on lands there (each case in its own interpreter: JAX
fixes the cache at its first compile)."""

import importlib.util
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
CAP = 4 << 30 if importlib.util.find_spec("filelock") else -1  # JAX evicts only with filelock
SCRIPT = """
import jax, jax.numpy as jnp
from rl2ac_jax import compile_cache
print(compile_cache.enable())
print(jax.config.jax_compilation_cache_dir, jax.config.jax_compilation_cache_max_size)
jax.jit(lambda x: jnp.sin(x) * 2)(jnp.ones(3)).block_until_ready()
"""


def _run(tmp_path, **env):
    base = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", "RL2AC_JAX_CACHE")}
    base.update({"JAX_PLATFORMS": "cpu", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
                 "XDG_CACHE_HOME": str(tmp_path / "xdg"), "PYTHONPATH": str(ROOT), **env})
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=base, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split("\n")[:2]


def _entries(folder: pathlib.Path) -> list:
    return [p for p in folder.rglob("*") if p.is_file()] if folder.exists() else []


def test_the_cache_defaults_to_the_user_cache_folder_and_fills(tmp_path):
    default = tmp_path / "xdg" / "rl2ac_jax" / "xla"
    assert _run(tmp_path) == [str(default), f"{default} {CAP}"]
    assert _entries(default)  # the program was written there


def test_rl2ac_jax_cache_names_the_folder_or_turns_it_off(tmp_path):
    mine = tmp_path / "mine"
    assert _run(tmp_path, RL2AC_JAX_CACHE=str(mine)) == [str(mine), f"{mine} {CAP}"]
    assert _entries(mine)
    assert _run(tmp_path, RL2AC_JAX_CACHE="off")[0] == "None"
    assert not _entries(tmp_path / "xdg")  # off: nothing written to the default either


def test_jax_s_own_variable_wins(tmp_path):
    theirs = tmp_path / "theirs"
    got = _run(tmp_path, JAX_COMPILATION_CACHE_DIR=str(theirs), RL2AC_JAX_CACHE=str(tmp_path / "mine"))
    assert got == [str(theirs), f"{theirs} -1"]  # JAX's own settings, untouched
    assert _entries(theirs) and not _entries(tmp_path / "mine")


def test_the_folder_is_capped_where_jax_can_evict(tmp_path):
    stub = tmp_path / "stub"  # a filelock module on the path: what enable() looks for
    stub.mkdir()
    (stub / "filelock.py").write_text("")
    folder = tmp_path / "capped"
    got = _run(tmp_path, RL2AC_JAX_CACHE=str(folder), PYTHONPATH=f"{ROOT}{os.pathsep}{stub}")
    assert got == [str(folder), f"{folder} {4 << 30}"]
