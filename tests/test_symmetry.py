"""Symmetry planes (resolution.symmetry, docs/physics.md §8.7): half a plate2d (a quarter of a
plate3d) with mirror planes through the plate's centre against the whole tank at the same dx.

The images across a plane are the fluid twins they stand for, so a half run is the full run
computed once per twin pair: the probes agree to float32 noise, far inside the goal of 0.5 %.
Measured (cpu, float32, 2026-12-22, AMD EPYC 2-core VM), half or quarter against full:

* plate2d, dx = 0.04, to 2 ms, seed scheme: P1-P3 peaks within 7.6e-6, their impulses within
  3.4e-6, the whole series within 2.2e-5 of the peak (138 steps each);
* plate2d, the accurate preset with the tank's Riemann wall (every wall rule a symmetry image
  must not take): peaks within 1.7e-7, impulses 3.1e-8, series 1.4e-6;
* plate3d (accurate preset), dx = 0.04, to 1.5 ms, the quarter: P1-P3, Y1, Y3 peaks within
  6.2e-7, impulses within 3.5e-6, series within 1.3e-5 of the peak.

TOLERANCE = 1e-4 is ten times the largest of those, and fifty times below the goal. What it
catches, measured by breaking the code on purpose: the images tagged as tank ghosts (walls to
Fourtakas' diffusion and the Riemann rules; accurate preset, 2D) move P2's peak by 6.6e-3 and
the series by 7.1e-3 of the peak; leaving out the twins' plate ghosts (the composite images)
moves P2's peak by 7.8e-2 and its impulse by 0.21 (seed scheme).
"""

import functools
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, assert_resumes_bit_for_bit, use_backend

from taichi_sph.analysis.report import probe_report
from taichi_sph.config import scene
from taichi_sph.errors import SceneError
from taichi_sph.io import runner
from taichi_sph.io.hdf5 import read_run
from taichi_sph.sph.solver import Simulation

TOLERANCE = 1e-4  # of the full run's value; measured at most 1.3e-5 (module docstring)
COARSE_2D = ["resolution.dx=0.04", "time.end=0.002"]
COARSE_3D = ["resolution.dx=0.04", "time.end=0.0015"]
HALF = 'resolution.symmetry=["x"]'
QUARTER = 'resolution.symmetry=["x", "y"]'
ACCURATE_WALLS = ["numerics.preset=accurate", "boundary.tank_ghost_pressure=riemann"]


@functools.cache
def run_file(tmp: str, name: str, overrides: tuple[str, ...]):
    """`name` with `overrides` run through the run loop into a file in `tmp` (cpu, float32)."""
    use_backend("cpu")
    s = scene.load(name, list(overrides))
    out = os.path.join(tmp, f"{name}-{abs(hash(overrides))}.h5")
    runner.run(s, out, force=True, progress=False, overrides=list(overrides))
    return read_run(out)


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return str(tmp_path_factory.mktemp("symmetry"))


def assert_same_report(full, part, names):
    """report's table (peaks and impulses of every probe) of `part` within TOLERANCE of `full`'s."""
    want = {r["probe"]: r for r in probe_report(full)}
    got = {r["probe"]: r for r in probe_report(part)}
    assert sorted(got) == sorted(want) == sorted(names)
    for name in names:
        for key in ("peak_pa", "impulse_seed_pa_s", "impulse_integral_pa_s"):
            assert got[name][key] == pytest.approx(want[name][key], rel=TOLERANCE), (name, key)
        assert got[name]["peak_time"] == pytest.approx(want[name]["peak_time"], abs=1e-9), name
    n = min(len(full.time), len(part.time))
    assert abs(len(full.time) - len(part.time)) <= 1
    for name in names:  # the whole series, not only its peak
        scale = np.abs(full.probes[name]).max()
        assert np.abs(full.probes[name][:n] - part.probes[name][:n]).max() < TOLERANCE * scale, name


# -- 2D: half against full --------------------------------------------------------------------

@pytest.mark.parametrize("numerics", [(), tuple(ACCURATE_WALLS)], ids=["seed", "accurate-riemann-tank"])
def test_half_plate2d_reads_as_the_whole_tank(tmp, numerics):
    """plate2d at dx = 0.04 to 2 ms, half (x >= 3 m) against full: P1-P3's peaks, impulses and
    series within TOLERANCE, with the seed's scheme and with every wall rule the images must
    not take (Fourtakas' diffusion, the Riemann dissipation's skip, the plate's and the tank's
    Riemann pressure)."""
    full = run_file(tmp, "plate2d", (*COARSE_2D, *numerics))
    half = run_file(tmp, "plate2d", (*COARSE_2D, *numerics, HALF))
    assert half.attrs["n_fluid"] * 2 == full.attrs["n_fluid"]
    assert_same_report(full, half, ["P1", "P2", "P3"])


def test_twin_probes_and_the_plate_map_are_exact_mirrors(tmp):
    """A probe across the plane is read at its twin's point: P1 (offset -0.1 m) is P3 (+0.1 m)
    to the bit; the plate map is whole, strip k the mirror of strip 24 - k, and within
    TOLERANCE of the full run's map."""
    half = run_file(tmp, "plate2d", (*COARSE_2D, HALF))
    full = run_file(tmp, "plate2d", tuple(COARSE_2D))
    np.testing.assert_array_equal(half.probes["P1"], half.probes["P3"])
    assert half.probe_attrs["P1"]["initial_location"][0] == pytest.approx(3.0 - 0.1)  # where the scene put it
    got, want = half.plate_map(), full.plate_map()
    assert got.pressure.shape == want.pressure.shape
    np.testing.assert_array_equal(got.pressure, got.pressure[:, ::-1])
    n = min(len(got.pressure), len(want.pressure))
    assert np.abs(got.pressure[:n] - want.pressure[:n]).max() < TOLERANCE * np.abs(want.pressure).max()


def test_frames_hold_the_whole_tank(tmp):
    """Every frame of the half run holds the computed particles and their mirror images: the
    full run's count, the full run's particles (matched at t = 0) within a hair at 2 ms."""
    half = run_file(tmp, "plate2d", (*COARSE_2D, HALF))
    full = run_file(tmp, "plate2d", tuple(COARSE_2D))
    assert len(half.frame_keys) == len(full.frame_keys)
    first_half, first_full = half.frame(0), full.frame(0)
    n = half.attrs["n_fluid"]
    assert len(first_half["position"]) == len(first_full["position"]) == 2 * n
    np.testing.assert_array_equal(first_half["position"][n:, 0], 6.0 - first_half["position"][:n, 0])
    # the same lattice: match each row of one to the other's by position
    order_half = np.lexsort(np.round(first_half["position"] / 1e-4).T.astype(np.int64))
    order_full = np.lexsort(np.round(first_full["position"] / 1e-4).T.astype(np.int64))
    np.testing.assert_allclose(first_half["position"][order_half], first_full["position"][order_full], atol=1e-6)
    last_half, last_full = half.frame(-1), full.frame(-1)
    assert last_half["time"] == pytest.approx(last_full["time"], abs=1e-9)
    moved = np.abs(last_full["position"] - first_full["position"]).max()
    assert moved > 1e-3  # the plate has pushed the water
    gap = np.abs(last_half["position"][order_half] - last_full["position"][order_full]).max()
    assert gap < 1e-3 * moved
    # one particle's density, not a kernel sum: float32 noise is its ulp (6e-5 kg/m^3) times the
    # steps, and Tait's c0^2 turns 1e-3 kg/m^3 into 120 Pa (measured: 1.2e-6 of rho, 3.4e-4 of the peak)
    drho = np.abs(last_half["density"][order_half] - last_full["density"][order_full]).max()
    assert drho < 1e-5 * 1000.0
    dp = np.abs(last_half["pressure"][order_half] - last_full["pressure"][order_full]).max()
    assert dp < 3e-3 * np.abs(last_full["pressure"]).max()
    u = last_half["velocity"]
    np.testing.assert_array_equal(u[n:, 0], -u[:n, 0])  # the images' normal velocity negated
    np.testing.assert_array_equal(u[n:, 1], u[:n, 1])


def test_half_run_resumes_bit_for_bit(tmp, monkeypatch, tmp_path):
    """Interrupted at step 60 of 138 and resumed: the uninterrupted half run's series to the bit
    (the checkpoint holds the computed half; its images follow from it)."""
    want = run_file(tmp, "plate2d", (*COARSE_2D, HALF))
    s = scene.load("plate2d", [*COARSE_2D, HALF])
    assert_resumes_bit_for_bit(s, Simulation(s), want, tmp_path / "interrupted.h5", 60, [*COARSE_2D, HALF],
                               monkeypatch)


# -- 3D: the quarter against the whole tank ---------------------------------------------------

def test_quarter_plate3d_reads_as_the_whole_tank(tmp):
    """plate3d (the accurate preset) at dx = 0.04 to 1.5 ms, the quarter x >= 0.8 m, y >= 0.8 m
    against the whole tank: every probe's peak, impulses and series within TOLERANCE; a quarter
    of the particles; frames of the whole tank's count; the twins equal (P1 = P3, Y1 = Y3; P1 and
    Y1 are mirrors in the diagonal, which is no plane: equal to noise only)."""
    full = run_file(tmp, "plate3d", tuple(COARSE_3D))
    quarter = run_file(tmp, "plate3d", (*COARSE_3D, QUARTER))
    assert quarter.attrs["n_fluid"] * 4 == full.attrs["n_fluid"] == 12800
    assert_same_report(full, quarter, ["P1", "P2", "P3", "Y1", "Y3"])
    np.testing.assert_array_equal(quarter.probes["P3"], quarter.probes["P1"])  # twins across x = 0.8 m
    np.testing.assert_array_equal(quarter.probes["Y3"], quarter.probes["Y1"])  # across y = 0.8 m
    frame = quarter.frame(-1)
    assert len(frame["position"]) == 12800
    got, want = quarter.plate_map(), full.plate_map()
    np.testing.assert_array_equal(got.pressure, got.pressure[:, ::-1, :])
    np.testing.assert_array_equal(got.pressure, got.pressure[:, :, ::-1])
    n = min(len(got.pressure), len(want.pressure))
    assert np.abs(got.pressure[:n] - want.pressure[:n]).max() < TOLERANCE * np.abs(want.pressure).max()


# -- the scene: what is computed, what is refused ------------------------------------------------

@pytest.mark.quick
def test_half_and_quarter_hold_half_and_a_quarter_of_the_particles():
    full2, half2 = scene.load("plate2d", COARSE_2D), scene.load("plate2d", [*COARSE_2D, HALF])
    assert half2.n_fluid * 2 == full2.n_fluid and half2.symmetry_axes == (0,) and half2.domain_low == (3.0,)
    assert half2.fluid_lattice()[:, 0].min() > 3.0
    full3 = scene.load("plate3d", COARSE_3D)
    for sym, parts in ((QUARTER, 4), (HALF, 2), ('resolution.symmetry=["y"]', 2)):
        s = scene.load("plate3d", [*COARSE_3D, sym])
        assert s.n_fluid * parts == full3.n_fluid, sym
    assert scene.load("plate3d", [*COARSE_3D, QUARTER]).whole().n_fluid == full3.n_fluid
    assert full2.symmetry_axes == () and full2.resolution.symmetry == ()


@pytest.mark.quick
@pytest.mark.parametrize("name, overrides, words", [
    ("plate2d", ['resolution.symmetry=["y"]'], ["resolution.symmetry", "'y'", "2D"]),
    ("plate2d", ['resolution.symmetry=["z"]'], ["resolution.symmetry", "'z'", "vertical"]),
    ("plate3d", ['resolution.symmetry=["z"]'], ["resolution.symmetry", "'z'", "vertical"]),
    ("plate2d", ['resolution.symmetry=["w"]'], ["resolution.symmetry", "unknown axis 'w'"]),
    ("plate2d", ['resolution.symmetry=["x", "x"]'], ["resolution.symmetry", "twice"]),
    ("plate2d", ['resolution.symmetry="x"'], ["resolution.symmetry", "a list of strings"]),
    ("plate2d", ["resolution.symmetry=[0]"], ["resolution.symmetry", "a list of strings"]),
    ("dambreak2d", [HALF], ["resolution.symmetry", "no [plate]"]),
    ("hydrostatic2d", [HALF], ["resolution.symmetry", "no [plate]"]),
    ("plate2d_air", [HALF], ["resolution.symmetry", "[air]"]),
    ("plate2d", [HALF, "plate.centre=[2.5]"], ["plate.centre", "tank's centre along x"]),
    ("plate3d", [QUARTER, "plate.centre=[0.8, 0.7]"], ["plate.centre", "tank's centre along y"]),
    ("plate2d", [HALF, "tank.water_length=5.0"], ["tank.water_length", "fill the tank along x"]),
    ("plate2d", [HALF, "resolution.dx=0.0705"], ["resolution.dx", "85 columns", "odd"]),
])
def test_asymmetric_or_impossible_planes_are_refused(name, overrides, words):
    with pytest.raises(SceneError) as err:
        scene.load(name, overrides)
    message = str(err.value)
    assert all(w in message for w in words), message
    assert "\n" not in message


def test_a_plate_off_one_axis_may_still_mirror_the_other():
    """Only the axes named need the plate on the tank's centre."""
    s = scene.load("plate3d", [*COARSE_3D, HALF, "plate.centre=[0.8, 0.7]"])
    assert s.symmetry_axes == (0,) and s.domain_low == (0.8, 0.0)


def test_the_command_line_refuses_a_bad_plane_with_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "run", "plate2d", "--set", 'resolution.symmetry=["y"]',
                           "--out", str(tmp_path / "x.h5"), "--quiet"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "resolution.symmetry" in proc.stderr and "'y'" in proc.stderr
    assert not (tmp_path / "x.h5").exists()


def test_render_draws_a_half_runs_file_whole(tmp, tmp_path):
    """`taichi-sph render` of a half run's file draws the whole tank: the still of the last frame
    is the mirror image of itself about the plate centre (as the whole run's would be)."""
    import imageio.v3 as iio

    from taichi_sph.render import FrameOptions
    from taichi_sph.render.movie import render_file

    half = run_file(tmp, "plate2d", (*COARSE_2D, HALF))
    done = render_file(half.path, tmp_path / "half.mp4", size=(320, 200), stills=(0.002,),
                       options=FrameOptions(mode="particles", region=(2.5, 3.5, 0.0, 1.3)))
    image = iio.imread(done["stills"][0]).astype(int)
    # the plot region 2.5-3.5 m is centred on the plate at x = 3 m: the water's rows below the
    # surface, left against right, mirror each other up to the dots' rasterisation
    lay_rows = slice(image.shape[0] // 2, image.shape[0] - 10)
    from taichi_sph.render.layout import Layout
    lay = Layout.fit((320, 200), (2.5, 3.5, 0.0, 1.3))
    c = lay.image_index(3.0, 0.5)[1]
    width = min(c - lay.plot.x0, lay.plot.x0 + lay.plot.width - c) - 2
    left = image[lay_rows, c - width:c]
    right = image[lay_rows, c + 1:c + 1 + width][:, ::-1]
    assert np.abs(left - right).mean() < 8, np.abs(left - right).mean()
    assert image[lay_rows, c - width:c + width].std() > 5  # water drawn, not a blank plot
