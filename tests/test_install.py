"""The installed package stands alone: `pip install .` gives every module that a user runs, and
none of them imports `benchmarks` (a folder of the checkout that is not installed)."""

import ast
import pathlib
import site
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
INSTALLED = ("rl2ac_jax", "envs", "train", "eval")  # pyproject.toml's packages.find include


def _imports(path: pathlib.Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def test_no_installed_module_imports_benchmarks_or_tests():
    bad = [f"{p.relative_to(ROOT)}: {name}" for pkg in INSTALLED for p in sorted((ROOT / pkg).rglob("*.py"))
           for name in _imports(p) if name.split(".")[0] in ("benchmarks", "tests", "studies")]
    assert not bad, bad


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh venv with the package pip-installed from the checkout (no deps: they come from the
    running interpreter's site-packages through a .pth file, which adds no checkout path)."""
    tmp = tmp_path_factory.mktemp("install")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    target = pathlib.Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                         check=True, capture_output=True, text=True).stdout.strip())
    # plain paths in a .pth are added as they are: the .pth files there (an editable install's
    # path to the checkout) are not read, and the venv's own site-packages (the new install) comes first
    (target / "deps.pth").write_text("".join(p + "\n" for p in site.getsitepackages()))
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index",
                        "--quiet", "--target", str(target), str(ROOT)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    return python, target, elsewhere


def _run(installed, *args):
    python, _, elsewhere = installed
    env = {"PATH": "/usr/bin:/bin", "JAX_PLATFORMS": "cpu", "HOME": str(elsewhere)}
    return subprocess.run([str(python), *args], cwd=elsewhere, env=env, capture_output=True, text=True, timeout=300)


def test_the_install_holds_the_packages_and_not_the_checkout(installed):
    _, target, _ = installed
    assert all((target / pkg / "__init__.py").is_file() for pkg in INSTALLED)
    assert (target / "envs" / "a1" / "xmls").is_dir()
    r = _run(installed, "-c", "import train, eval; print(train.__file__, eval.__file__)\n"
                              "import importlib.util as u; assert u.find_spec('benchmarks') is None")
    assert r.returncode == 0, r.stderr[-3000:]
    assert str(ROOT) not in r.stdout and str(target) in r.stdout


def test_ship_help_runs_from_outside_the_checkout(installed):
    r = _run(installed, "-m", "train.ship", "--help")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "--walk-json" in r.stdout and "--terrain-json" in r.stdout


def test_the_walk_criteria_import_from_outside_the_checkout(installed):
    r = _run(installed, "-c", "from train import ship; from eval import walk, terrain_walk\n"
                              "assert ship.CRITERIA is walk.CRITERIA and terrain_walk.CHECKS is walk.TERRAIN_CHECKS\n"
                              "ship.missing_terrain_checks({})")
    assert r.returncode == 0, r.stderr[-3000:]
