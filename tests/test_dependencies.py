"""Every third-party module the package imports is declared in pyproject.toml: the base
dependencies for what run, report, bench, render and view need, the `cluster` extra for Dask
(imported by platform/cluster.py alone), and the test extra holds the cluster extra, so the
suite tests the cluster commands. Read from the source (ast), so an import added without its
declaration fails here before a user's fresh install does."""

import ast
import re
import sys

import pytest
from conftest import ROOT, WITHOUT_DASK

from taichi_sph.platform.tomlcompat import tomllib

# import name -> distribution name
DISTRIBUTION = {"taichi": "taichi", "numpy": "numpy", "h5py": "h5py", "imageio": "imageio",
                "matplotlib": "matplotlib", "tomli": "tomli", "distributed": "dask", "dask": "dask",
                "dask_jobqueue": "dask-jobqueue", "PIL": "pillow", "psutil": "psutil", "pytest": "pytest",
                "hypothesis": "hypothesis", "nbformat": "nbformat", "nbclient": "nbclient"}
CLUSTER_ONLY = {"distributed", "dask", "dask_jobqueue"}


def project():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def names(requirements):
    return {re.match(r"[A-Za-z0-9_.-]+", r).group(0).lower() for r in requirements}


def third_party_imports(folder):
    """{top-level module: files importing it} for absolute imports outside the stdlib."""
    found: dict[str, set[str]] = {}
    for path in sorted(folder.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            else:
                continue
            for module in modules:
                top = module.split(".")[0]
                if top not in sys.stdlib_module_names and top not in ("taichi_sph", "conftest") \
                        and not (folder / f"{top}.py").exists():
                    found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


@pytest.mark.quick
def test_every_import_of_the_package_is_declared():
    meta = project()
    base = names(meta["dependencies"])
    cluster = names(meta["optional-dependencies"]["cluster"])
    for module, files in third_party_imports(ROOT / "taichi_sph").items():
        assert module in DISTRIBUTION, f"{module} (imported by {sorted(files)}) is not in this test's table"
        if module in CLUSTER_ONLY:
            assert DISTRIBUTION[module] in cluster and DISTRIBUTION[module] not in base, module
            assert files == {"taichi_sph/platform/cluster.py"}, f"Dask imported outside platform/cluster.py: {files}"
        else:
            assert DISTRIBUTION[module] in base, f"{module} (imported by {sorted(files)}) is not a dependency"


@pytest.mark.quick
def test_the_base_install_has_no_dask_and_the_test_extra_has_the_cluster_extra():
    meta = project()
    extras = meta["optional-dependencies"]
    assert not names(meta["dependencies"]) & {"dask", "dask-jobqueue", "distributed"}
    assert names(extras["cluster"]) == {"dask", "dask-jobqueue"}
    assert set(extras["cluster"]) <= set(extras["test"])
    for module in third_party_imports(ROOT / "tests"):
        assert DISTRIBUTION.get(module) in names(extras["test"]) | names(meta["dependencies"]), module


def test_the_docs_scripts_imports_are_declared():
    meta = project()
    declared = names(meta["dependencies"]) | names(meta["optional-dependencies"]["docs"])
    for module, files in third_party_imports(ROOT / "docs").items():
        assert DISTRIBUTION.get(module) in declared, f"{module} (imported by {sorted(files)}) is not declared"


def test_run_report_and_render_need_no_dask(tmp_path):
    """The base install's commands with Dask made unimportable (as where the cluster extra is
    not installed): run and report complete, and a sweep on a scheduler that needs Dask (tcp)
    says which extra it needs (on the local scheduler it runs in a process pool: test_local_pool.py)."""
    import subprocess

    out = tmp_path / "still.h5"
    def taichi_sph(*args):
        return subprocess.run([sys.executable, "-c", WITHOUT_DASK, *args], cwd=tmp_path, capture_output=True, text=True,
                              timeout=300)

    done = taichi_sph("run", "hydrostatic2d", "--set", "time.end=0.002", "--out", str(out), "--quiet",
                      "--keep-awake", "off")
    assert done.returncode == 0, done.stderr
    done = taichi_sph("report", str(out))
    assert done.returncode == 0 and "mid_depth" in done.stdout, done.stderr
    done = taichi_sph("render", "--help")
    assert done.returncode == 0, done.stderr
    done = taichi_sph("sweep", str(tmp_path / "sweep"), "--scheduler", "tcp://127.0.0.1:8786")
    assert done.returncode == 2 and 'pip install "taichi-sph[cluster]"' in done.stderr, done.stderr
