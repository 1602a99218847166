"""The eval/ and envs/ layers' structure: each module imports first in a fresh interpreter (no
import circle hidden by the order of imports), eval/conditions.py depends on envs/ and rl2ac_jax/
only, only the CLIs (eval/__main__, eval/merge) and the video import the registry, condition
names are read through their GridPoint (no text matching in eval/), a grid's new axis is one line (its metrics with it:
tests/test_grid_axes.py), and the renamed CLI flags still take their old names with a warning."""

import ast
import dataclasses
import os
import re
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _modules(package: str) -> list[str]:
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append(".".join(parts))
    return out


MODULES = _modules("eval") + _modules("envs")


# Run in one fresh interpreter: the third-party libraries are imported once, then every project
# module is imported first in a forked child of that interpreter (no module of eval/, envs/ or
# rl2ac_jax/ loaded before it), so a module that works only after another fails on its own.
_FORK_IMPORTS = r"""
import importlib, os, sys
for lib in ("numpy", "scipy", "jax", "jax.numpy", "mujoco", "mujoco.mjx", "brax", "brax.envs", "flax", "optax",
            "orbax.checkpoint", "matplotlib", "matplotlib.pyplot", "PIL", "tyro", "tqdm"):
    try:
        importlib.import_module(lib)
    except ImportError:
        pass
assert not [m for m in sys.modules if m.split(".")[0] in ("eval", "envs", "rl2ac_jax", "train")]
failed = {}
for name in sys.argv[1:]:
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        try:
            importlib.import_module(name)
            code, msg = 0, b""
        except BaseException as e:
            code, msg = 1, f"{type(e).__name__}: {e}".splitlines()[0].encode()
        os.write(write, msg)
        os._exit(code)
    os.close(write)
    msg = os.read(read, 4096).decode()
    os.close(read)
    if os.waitpid(pid, 0)[1] != 0:
        failed[name] = msg or "died"
print(repr(failed))
"""


def test_each_eval_and_envs_module_imports_first_in_a_fresh_interpreter():
    """Every module of eval/ and envs/ as the first project import of its own (forked) interpreter:
    a module that works only because another was imported first (a late import papering over a
    circle) fails."""
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, "-c", _FORK_IMPORTS, *MODULES], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr.strip().splitlines()[-3:]
    failed = eval(out.stdout.strip().splitlines()[-1])
    assert not failed, failed


def test_the_fork_check_catches_a_module_that_needs_another_imported_first(tmp_path):
    """The check above, on two throwaway modules: `late` uses `first.X` without importing it, so it
    imports only after `first`; alone in its child it fails, `first` passes."""
    (tmp_path / "pkgx").mkdir()
    (tmp_path / "pkgx" / "__init__.py").write_text("")
    (tmp_path / "pkgx" / "first.py").write_text("import sys\nX = 1\n")
    (tmp_path / "pkgx" / "late.py").write_text("import sys\nY = sys.modules['pkgx.first'].X\n")
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(tmp_path)}
    script = _FORK_IMPORTS.replace("import importlib, os, sys\n", "import importlib, os, sys\nimportlib.invalidate_caches()\n")
    out = subprocess.run([sys.executable, "-c", script, "pkgx.first", "pkgx.late"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    failed = eval(out.stdout.strip().splitlines()[-1])
    assert list(failed) == ["pkgx.late"] and "KeyError" in failed["pkgx.late"], failed


def _top_level_imports(path: pathlib.Path) -> set[str]:
    """The modules a file imports at its top level (not inside functions)."""
    out = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return out


def _eval_graph() -> dict[str, set[str]]:
    """eval's modules and subpackages (eval/tune/ is one node, "tune") -> those they import at top level."""
    node = lambda path: path.relative_to(ROOT / "eval").parts[0].removesuffix(".py")  # noqa: E731
    files = sorted((ROOT / "eval").rglob("*.py"))
    names = {node(p) for p in files}
    graph: dict[str, set[str]] = {}
    for p in files:
        deps = {m.split(".")[1] for m in _top_level_imports(p) if m.startswith("eval.") and m.split(".")[1] in names}
        graph.setdefault(node(p), set()).update(deps - {node(p)})
    return graph


def test_eval_has_no_import_circle_and_conditions_imports_only_envs_and_rl2ac_jax():
    graph = _eval_graph()
    state = {}

    def visit(m, stack):
        if state.get(m) == "done":
            return
        assert state.get(m) != "open", f"import circle: {' -> '.join(stack + [m])}"
        state[m] = "open"
        for n in sorted(graph.get(m, ())):
            visit(n, stack + [m])
        state[m] = "done"

    for m in sorted(graph):
        visit(m, [])
    first_party = ("eval", "envs", "rl2ac_jax", "train", "benchmarks", "studies")
    deps = {m.split(".")[0] for m in _top_level_imports(ROOT / "eval" / "conditions.py")}
    assert not {d for d in deps if d in first_party} - {"envs", "rl2ac_jax"}, deps
    importers = {m for m, deps in graph.items() if "registry" in deps}
    assert importers <= {"__main__", "merge", "video", "experiments"}, importers  # experiments: the old names


def test_no_condition_name_is_matched_as_text_in_eval():
    """Condition names are written and read in one place (eval/conditions.py GridPoint)."""
    for path in (ROOT / "eval").rglob("*.py"):
        if path.name == "conditions.py":
            continue
        text = path.read_text()
        assert 'split("|")' not in text and "split('|')" not in text, path
        assert not re.search(r"(startswith|endswith)\([^)]*\|", text), path  # startswith(f"{name}|...") and the like


def test_grid_point_names_read_back_to_their_point():
    from eval import compensators, conditions, grid_axes, grids

    for conds in (grids.gain_sweep(), grids.leakage_sweep(), compensators.compensators()):
        for c in (p for c in conds for p, _ in grid_axes.points(c)):
            p = conditions.GridPoint.of(c.name)
            assert p.name == c.name and p.on(p.base).name == c.name
            assert p.base in {"nominal", "none"} | set(conditions.GAIN_DISTURBANCES) | set(
                conditions.COMPENSATOR_DISTURBANCES), c.name
    p = conditions.GridPoint("payload_10kg", (("kappa", 1.2), ("lambda0", 1.0), ("k0", 200.0), ("start", "fast")))
    assert p.name == "payload_10kg|k1.2|l1.0|k0200.0|fast"
    robust = conditions.GridPoint.of("rf_torque|rl2ac|robust")
    assert robust.law == "rl2ac" and robust.robust and robust.on("nominal").name == "nominal|rl2ac|robust"


def test_a_new_grid_axis_is_one_line(monkeypatch):
    """leakage_sweep with one more axis (K̂'s bound): one entry in its grid's dict. Every point then
    sets it, the grid doubles, the names stay unique, and the PD rows are unchanged."""
    from eval import grid_axes, grids
    from rl2ac_jax import controller as ctrl

    def points(conds):
        return [p for c in conds for p, _ in grid_axes.points(c)]

    before = points(grids.leakage_sweep())
    monkeypatch.setattr(grids, "LEAK_GRID", {**grids.LEAK_GRID, "k_hat_max": (30.0, 60.0)})  # the one line
    after = points(grids.leakage_sweep())
    prop = [c for c in after if "proposed" in c.modes]
    assert len(prop) == 2 * sum("proposed" in c.modes for c in before)
    assert [c.name for c in after if "baseline" in c.modes] == [c.name for c in before if "baseline" in c.modes]
    assert len({c.name for c in after}) == len(after)
    assert {c.settings["k_hat_max"] for c in prop} == {30.0, 60.0}
    assert "payload_10kg|k1.2|l1.0|k05.0|s0.3|k_hat_max30" in {c.name for c in prop}
    for c in prop:
        ctrl.Params(**c.settings)  # a valid setting


@pytest.mark.parametrize("old, new", [("--only", "--conditions")])
def test_renamed_flags_take_their_old_names_with_a_warning(old, new, capsys):
    from eval import __main__ as cli

    argv = ["--experiment", "heavy_load", "--checkpoint", "untrained"]
    assert cli.main(argv + [new, "nosuch"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: heavy_load has no condition 'nosuch'") and "\n" not in err
    with pytest.warns(FutureWarning, match=f"{old} is deprecated, use {new}"):
        assert cli.main(argv + [old, "nosuch"]) == 2
    assert capsys.readouterr().err.strip() == err
    with pytest.warns(FutureWarning, match="--disturbance is deprecated, use --tune-target"):
        with pytest.raises(SystemExit, match="unknown --disturbance 'ice'"):
            cli.main(["--experiment", "tune", "--disturbance", "ice", "--checkpoint", "untrained"])
    with pytest.raises(SystemExit, match="'ice'"):
        cli.main(["--experiment", "tune", "--tune-target", "ice", "--checkpoint", "untrained"])
    args = cli._renamed(dataclasses.replace(cli.Args(), conditions="a"))
    assert args.only == "a" and args.disturbance == args.tune_target == "heavy_load"
