"""The package as a user meets it: a wheel built from this tree, installed into a fresh virtual
environment, and the command line run from a directory that is not the repository.

Offline by design (CI's installs are slow): the wheel is built with the .venv's own setuptools,
the fresh environment is made by the .venv's base interpreter, and the dependencies (taichi,
numpy, h5py, ...) are the .venv's, made visible by a .pth file that lists the .venv's
site-packages. A plain path line in a .pth only appends that directory to sys.path; the .pth
files inside it are not run, so the .venv's editable install of taichi_sph (a finder loaded by
a .pth there) never loads, and `import taichi_sph` can only find the installed wheel.
"""

import base64
import csv
import email.parser
import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import ROOT

pytestmark = pytest.mark.slow

# What a wheel is built from: the build reads nothing else (pyproject.toml names README.md).
# A copy, so that a stale build/ of the checkout cannot slip files into the wheel.
BUILD_INPUTS = ("pyproject.toml", "README.md", "taichi_sph", "scenes")
COARSE = ["--set", "resolution.dx=0.04", "--set", "time.end=0.002"]
END_TIME = 0.002
REPORT_FILES = ("report.md", "peaks.csv", "impulses.csv", "acoustic.csv", "runs.csv", "goals.csv")


def _run(cmd, cwd, env=None, timeout=300):
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    if proc.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, cmd))}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


def _copy_build_inputs(dest: Path) -> Path:
    for name in BUILD_INPUTS:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, dest / name)
    return dest


def _record_line(path: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{path},sha256={digest},{len(data)}"


def _wheel_by_hand(src: Path, dest: Path) -> Path:
    """What bdist_wheel does for a pure-Python package, for a setuptools without it (before 70.1
    bdist_wheel came from the separate `wheel` package, which `python -m venv` does not install).
    setuptools itself lays out the package from pyproject's packages and package data (build_py)
    and writes its metadata (egg_info); this zips the two as a wheel (PEP 427). Requires-Dist is
    left out: the wheel is installed with --no-deps."""
    work = dest / "by-hand"
    (work / "egg").mkdir(parents=True)
    _run([sys.executable, "-c", "from setuptools import setup; setup()", "-q",
          "egg_info", "--egg-base", work / "egg", "build_py", "--build-lib", work / "lib"], cwd=src)
    egg_info = next((work / "egg").glob("*.egg-info"))
    meta = email.parser.Parser().parsestr((egg_info / "PKG-INFO").read_text(), headersonly=True)
    name, version = meta["Name"].replace("-", "_"), meta["Version"]
    info = f"{name}-{version}.dist-info"
    files = {p.relative_to(work / "lib").as_posix(): p.read_bytes()
             for p in sorted((work / "lib").rglob("*")) if p.is_file()}
    files[f"{info}/METADATA"] = (egg_info / "PKG-INFO").read_bytes()
    files[f"{info}/entry_points.txt"] = (egg_info / "entry_points.txt").read_bytes()
    files[f"{info}/WHEEL"] = (b"Wheel-Version: 1.0\nGenerator: tests/test_install.py\n"
                              b"Root-Is-Purelib: true\nTag: py3-none-any\n")
    record = [_record_line(path, data) for path, data in files.items()] + [f"{info}/RECORD,,"]
    whl = dest / f"{name}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(whl, "w", zipfile.ZIP_DEFLATED) as z:
        for path, data in files.items():
            z.writestr(path, data)
        z.writestr(f"{info}/RECORD", "\n".join(record) + "\n")
    return whl


def build_wheel(src: Path, dest: Path) -> Path:
    """The wheel as pip builds it, with the .venv's setuptools and no download; by hand where
    that setuptools has no bdist_wheel."""
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
           "--disable-pip-version-check", "-q", "-w", dest, src]
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=300)
    if proc.returncode == 0:
        return next(dest.glob("taichi_sph-*.whl"))
    if "bdist_wheel" not in proc.stdout + proc.stderr:
        raise AssertionError(f"pip wheel: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return _wheel_by_hand(src, dest)


def base_python() -> Path:
    """The interpreter the .venv was made from: the fresh environment shares nothing with the
    .venv but the .pth that makes its dependencies visible."""
    base = Path(getattr(sys, "_base_executable", "") or sys.executable)
    if base.is_file():
        return base
    return Path(sys.base_prefix) / "bin" / f"python{sys.version_info.major}.{sys.version_info.minor}"


@dataclass
class Installed:
    wheel: Path
    source: Path  # the copy of the tree the wheel was built from: what the checks compare against
    env: Path
    site_packages: Path
    workdir: Path  # where the commands run: neither the repository nor the environment
    run_env: dict

    def python(self, code: str) -> subprocess.CompletedProcess:
        return _run([self.env / "bin" / "python", "-c", code], cwd=self.workdir, env=self.run_env)

    def taichi_sph(self, *args, timeout=300) -> subprocess.CompletedProcess:
        return _run([self.env / "bin" / "taichi-sph", *args], cwd=self.workdir, env=self.run_env,
                    timeout=timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Installed:
    tmp = tmp_path_factory.mktemp("install")
    source = _copy_build_inputs(tmp_path_factory.mktemp("source"))
    wheel = build_wheel(source, tmp_path_factory.mktemp("wheel"))
    env = tmp / "env"
    _run([base_python(), "-m", "venv", env], cwd=tmp)
    _run([env / "bin" / "python", "-m", "pip", "install", "--no-deps", "--no-index",
          "--disable-pip-version-check", "-q", wheel], cwd=tmp)
    site_packages = Path(_run([env / "bin" / "python", "-c",
                               "import sysconfig; print(sysconfig.get_path('purelib'))"], cwd=tmp).stdout.strip())
    # Written after the install: with the .venv's taichi-sph of the same version visible, pip
    # would call the wheel already installed and skip it.
    (site_packages / "venv_dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    run_env = {k: v for k, v in os.environ.items()
               if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "TAICHI_SPH_REFERENCE_DIR")}
    workdir = tmp / "work"
    workdir.mkdir()
    return Installed(wheel, source, env, site_packages, workdir, run_env)


@pytest.fixture(scope="module")
def run_file(installed) -> tuple[Path, subprocess.CompletedProcess]:
    proc = installed.taichi_sph("run", "plate2d", *COARSE, "--quiet")
    return installed.workdir / "renders" / "plate2d.h5", proc


def test_the_wheel_holds_every_module_scene_and_reference_table(installed):
    with zipfile.ZipFile(installed.wheel) as z:
        in_wheel = set(z.namelist())
    package = installed.source / "taichi_sph"
    expected = {f"taichi_sph/{p.relative_to(package).as_posix()}" for p in package.rglob("*")
                if p.is_file() and (p.suffix in (".py", ".csv", ".toml") or p.name == "py.typed")}
    expected |= {f"taichi_sph/scenes/{p.name}" for p in (installed.source / "scenes").glob("*")
                 if p.suffix in (".py", ".toml")}
    assert any(p.endswith("reference/plate_peak_pressures.csv") for p in expected)  # the walk saw them
    assert "taichi_sph/scenes/plate2d.toml" in expected
    assert sorted(expected - in_wheel) == []
    with zipfile.ZipFile(installed.wheel) as z:
        entry_points = next(n for n in in_wheel if n.endswith(".dist-info/entry_points.txt"))
        assert "taichi-sph = taichi_sph.cli:main" in z.read(entry_points).decode()


def test_the_installed_package_is_the_wheel_not_the_checkout(installed):
    probe = installed.python(
        "import json, sys, taichi, taichi_sph\n"
        "from taichi_sph.config import catalogue\n"
        "from taichi_sph.analysis import reference_tables as reference\n"
        "print(json.dumps(dict(package=taichi_sph.__file__, taichi=taichi.__file__,\n"
        "    scenes=str(catalogue.scene_dir()), names=catalogue.names(),\n"
        "    reference=str(reference.reference_dir()),\n"
        "    tables=sorted(p.name for p in reference.reference_dir().glob('*.csv')),\n"
        "    editable=[m for m in sys.modules if 'editable' in m])))")
    found = json.loads(probe.stdout.splitlines()[-1])
    site = installed.site_packages.resolve()
    for key in ("package", "scenes", "reference"):
        assert Path(found[key]).resolve().is_relative_to(site), (key, found[key], site)
    assert found["editable"] == []  # the .venv's editable finder was not loaded
    assert Path(found["taichi"]).resolve().is_relative_to(Path(sysconfig.get_path("purelib")).resolve())
    assert found["names"] == sorted(p.stem for p in (installed.source / "scenes").glob("*.toml"))
    tables = installed.source / "taichi_sph" / "analysis" / "reference"
    assert found["tables"] == sorted(p.name for p in tables.glob("*.csv")) and len(found["tables"]) >= 3


def test_run_by_name_writes_a_complete_file_in_the_working_directory(installed, run_file):
    path, proc = run_file
    assert "peak P2" in proc.stdout
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "complete"
        assert f["scene"].attrs["resolution.dx"] == pytest.approx(0.04)
        t = f["probes/time"][...]
        assert t[-1] >= END_TIME - 1e-4 and np.all(np.diff(t) > 0)
        assert np.all(np.isfinite(f["probes/P2"][...])) and np.max(f["probes/P2"][...]) > 0


def test_scenes_lists_every_shipped_scene(installed):
    lines = installed.taichi_sph("scenes").stdout.splitlines()
    listed = sorted(line.split()[0] for line in lines if line.strip())
    assert "plate2d" in listed
    assert listed == sorted(p.stem for p in (installed.source / "scenes").glob("*.toml"))
    plate = next(line for line in lines if line.split()[:1] == ["plate2d"])
    assert "flat plate impact" in plate  # its [scene] description, read from the installed file


def test_bench_runs_the_default_case(installed):
    proc = installed.taichi_sph("bench", "--steps", "3", "--warmup", "1", "--dx", "0.04", "--json")
    result = json.loads(proc.stdout[proc.stdout.index("{"):])
    assert result["case"] == "plate2d" and result["dx"] == pytest.approx(0.04)
    assert result["fluid"] == 150 * 25  # the 6 m x 1 m tank's water at dx = 0.04
    assert result["steps"] == 3
    assert result["particle_steps_per_s"] > 0


def test_matrix_report_on_the_run_reads_the_shipped_tables(installed, run_file):
    path, _ = run_file
    out = installed.workdir / "report"
    proc = installed.taichi_sph("matrix-report", path, "--out", out)
    for name in REPORT_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    plots = sorted(out.glob("*.png"))
    assert plots and f"plots: {len(plots)} written" in proc.stdout
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in plots)
    with open(out / "peaks.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    p2 = next(r for r in rows if r["probe"] == "P2")
    # V = 4 m/s, still water: the experiment's 16.98 bar and the seed's 17.50 bar (Table 1)
    assert float(p2["experiment_bar"]) == pytest.approx(16.98)
    assert float(p2["seed_sph_bar"]) == pytest.approx(17.50)


def _pieces(*parts: str) -> bytes:
    # Joined here, so that this file does not itself hold the names it looks for.
    return "".join(parts).encode()


FORBIDDEN = (_pieces("..", "/", "shared"), _pieces("DES", "IGN", ".md"))


@pytest.mark.quick
def test_no_file_names_the_seed_folder_or_its_design_notes():
    """The project's own files stand alone: its physics specification is docs/physics.md."""
    roots = [ROOT / "taichi_sph", ROOT / "tests", ROOT / "docs", ROOT / "scenes", ROOT / "README.md",
             ROOT / "renders" / "README.md"]
    files = [p for r in roots for p in ([r] if r.is_file() else r.rglob("*"))
             if p.is_file() and "__pycache__" not in p.parts]
    assert len(files) > 50
    hits = []
    for path in files:
        for number, line in enumerate(path.read_bytes().splitlines(), 1):
            hits += [f"{path.relative_to(ROOT)}:{number}: {word.decode()}" for word in FORBIDDEN if word in line]
    assert not hits, "\n".join(hits)
