"""Cases that differ only in the plate's speed, or only in the sound speed c0 (or in
fluid.aeration, which sets c0 through the mixture's sound speed), share their compiled kernels:
a sweep over velocities or over the matrix's aerations compiles once per machine. The plate's
speed reaches the kernels as arguments and fields, c0 and what derives from it as fields
(sph/sound_speed.py), never as compile-time constants; h and the particle mass still are (a
sweep over them compiles each).

Checked through Taichi's offline kernel cache: the second case adds no kernel to the cache.
"""

import os
import subprocess
import sys

import h5py
import pytest
from conftest import ROOT, SCENES

from taichi_sph.config import scene as scene_module
from taichi_sph.platform import backend
from taichi_sph.sph.health import PRESSURE_FACTOR
from taichi_sph.sph.solver import Simulation
from taichi_sph.sph.sound_speed import NAMES

COARSE = ("resolution.dx=0.04", "time.end=0.0005")


def cached_kernels(cache) -> set[str]:
    return {os.path.relpath(os.path.join(d, f), cache) for d, _, files in os.walk(cache) for f in files
            if not f.endswith((".lock", ".tcb"))}


def run_case(cache, *overrides, env_extra=None, arrays=False) -> dict:
    """Run plate2d (COARSE, then `overrides`) with the offline cache at `cache`; its probe series
    (and, with `arrays`, every numeric array the file holds, by path)."""
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache))
    env.pop(backend.CFG_OPTIMIZATION_ENV, None)  # the package's default, unless env_extra says
    env.update(env_extra or {})
    out = cache.parent / "case.h5"
    args = [sys.executable, "-m", "taichi_sph", "run", "plate2d", "--out", str(out), "--force", "--quiet",
            "--keep-awake", "off"]
    for item in COARSE + overrides:
        args += ["--set", item]
    done = subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    with h5py.File(out, "r") as f:
        if not arrays:
            return {name: f["probes"][name][:] for name in f["probes"]}
        found = {}
        f.visititems(lambda path, item: found.__setitem__(path, item[()])
                     if isinstance(item, h5py.Dataset) and item.dtype.kind in "fiu" else None)
        return found


def test_a_sweep_over_the_plates_speed_compiles_its_kernels_once(tmp_path):
    cache = tmp_path / "ticache"
    run_case(cache, "plate.velocity=4")
    first = cached_kernels(cache)
    assert first, "the run cached no kernels: the check would prove nothing"
    run_case(cache, "plate.velocity=7")
    assert cached_kernels(cache) == first
    run_case(cache, "resolution.h_over_dx=1.5")  # h is compiled in: new kernels (this keeps the check honest)
    assert cached_kernels(cache) != first


def test_a_sweep_over_the_aeration_compiles_its_kernels_once_and_each_case_runs_its_own_c0(tmp_path):
    cases = {  # the seed's matrix sets c0 per aeration; "brennen" derives it from fluid.aeration
        "0.78 % (brennen)": ('fluid.c0="brennen"', "fluid.aeration=0.0078"),
        "1.6 % (brennen)": ('fluid.c0="brennen"', "fluid.aeration=0.016"),
        "pure water": ("fluid.c0=350",),
    }
    cache = tmp_path / "ticache"
    series, first = {}, None
    for name, overrides in cases.items():
        series[name] = run_case(cache, *overrides)
        if first is None:
            first = cached_kernels(cache)
            assert first, "the run cached no kernels: the check would prove nothing"
        else:
            assert cached_kernels(cache) == first, f"{name}: compiled new kernels"

    # each case ran with its own c0, not the first case's compiled in: the first step is the CFL
    # bound at rest, dt = C h / c0 (Eq. 9.3; no speed yet, and sqrt(h / |a|) with |a| ~ g is
    # thousands of times longer), float32 time steps to 1e-5
    c0s = {}
    for name, overrides in cases.items():
        s = scene_module.load(SCENES / "plate2d.toml", list(COARSE + overrides))
        c0s[name] = s.c0
        times = series[name]["time"]
        assert times[1] - times[0] == pytest.approx(s.time.cfl * s.h / s.c0, rel=1e-5), name
    assert len(set(c0s.values())) == 3, c0s
    # and Tait's B follows c0: every case starts from the hydrostatic densities inverted with its
    # own c0, so the kernels' B gives the same first probe pressure (rho0 g times the probe's
    # depth, some 240 Pa here). A B left at another case's c0 would scale it by (c0 / c0')^2,
    # 1.5 to 17 here.
    reference = series["pure water"]["P2"][0]
    assert 100.0 < reference < 500.0
    for name in cases:
        assert series[name]["P2"][0] == pytest.approx(reference, rel=0.05), name


@pytest.mark.quick
def test_the_kernels_sound_speed_values_are_the_scenes(cpu):
    """What sph/sound_speed.py stores for the kernels, against the formulas written out here
    (float32 fields: to 1e-6), for an aerated scene with every c0-dependent option on."""
    s = scene_module.load(SCENES / "plate2d.toml", ["resolution.dx=0.04", 'fluid.c0="brennen"', "fluid.aeration=0.0102",
                                                    "fluid.artificial_viscosity=0.02", "fluid.delta_sph=0.1"])
    f, c0 = s.fluid, s.c0
    assert abs(c0 - 107.0) < 1.5  # the seed's c0 at 1.02 % (tests/test_scene.py)
    values = Simulation(s).fluid.acoustic
    b = c0 ** 2 * f.rho0 / f.gamma
    expected = dict(c0=c0, tait_b=b, tait_b_over_rho0=b / f.rho0, viscosity_speed=0.02 * c0,
                    diffusion=2 * 0.1 * s.h * c0, hydrostatic_gradient=f.rho0 * f.gravity / c0 ** 2,
                    pressure_cap_per_speed=PRESSURE_FACTOR * f.rho0 * c0,
                    # Tait at the cavitation floor's density gives fluid.min_pressure
                    min_density=f.rho0 * (1 + f.min_pressure / b) ** (1 / f.gamma))
    assert sorted(expected) == sorted(NAMES)
    for name, value in expected.items():
        assert getattr(values, name)[None] == pytest.approx(value, rel=1e-6), name


@pytest.mark.quick
def test_taichi_starts_without_its_cfg_optimisation_unless_asked(cpu, monkeypatch):
    """platform/backend.py turns Taichi's CFG optimisation off (70 % of the compile time);
    $TI_CFG_OPTIMIZATION gives the choice back to Taichi."""
    import taichi as ti

    assert ti.lang.impl.current_cfg().cfg_optimization is False
    monkeypatch.delenv(backend.CFG_OPTIMIZATION_ENV, raising=False)
    assert backend.compile_options() == {"cfg_optimization": False}
    monkeypatch.setenv(backend.CFG_OPTIMIZATION_ENV, "1")
    assert backend.compile_options() == {}


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["seed", "accurate"])
def test_the_cfg_optimisation_changes_no_bit(tmp_path, preset):
    """The same case compiled with and without Taichi's CFG optimisation: every array the file
    holds (probes, frames, checkpoint) equal to the bit, so turning it off for the compile time
    changes no result."""
    case = (f"numerics.preset={preset}", "time.end=0.002")
    without = run_case(tmp_path / "off" / "ticache", *case, arrays=True)
    with_it = run_case(tmp_path / "on" / "ticache", *case, env_extra={backend.CFG_OPTIMIZATION_ENV: "1"}, arrays=True)
    assert len(without) > 20 and sorted(without) == sorted(with_it)
    differ = [path for path in without if not (without[path] == with_it[path]).all()]
    assert not differ, differ
