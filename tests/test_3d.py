"""The 3D path: the seed's plate at coarse resolution (the same dimension-generic code as 2D)."""

import numpy as np
import pytest
from conftest import SCENES
from test_physics import run_probes

from taichi_sph.analysis import series
from taichi_sph.config import scene
from taichi_sph.sph.solver import Simulation

EDGE_PROBES = ("P1", "P3", "Y1", "Y3")  # 0.1 m from the centre P2 on the two axes


def test_coarse_3d_impact_is_symmetric_and_acoustic(cpu):
    s = scene.load(SCENES / "plate3d.toml", ["resolution.dx=0.04", "time.end=0.0012"])
    assert s.n_fluid == 40 * 40 * 8
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    names = [pr.name for pr in s.probes]
    edges = np.array([p[:, names.index(n)].max() for n in EDGE_PROBES])
    # the case is symmetric in x and y: the four edge probes agree within 5 %
    assert edges.max() / edges.min() < 1.05
    centre = p[:, names.index("P2")]
    theory = series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)
    assert 0.9 * theory < centre.max() < 1.8 * theory
    assert np.all(np.isfinite(p))

    # symmetric about both axes through the centre, as the named probes are
    map_times, steps, maps = sim.take_plate_maps()
    peak = maps[int(np.argmax(maps.max(axis=(1, 2))))]
    np.testing.assert_allclose(peak, peak[::-1, :], rtol=0.02, atol=0.01 * theory)
    np.testing.assert_allclose(peak, peak.T, rtol=0.02, atol=0.01 * theory)


def test_plate_map_reads_the_named_probes_at_their_positions(cpu):
    # The plate 0.15 m from the x = 0 wall: the flow is no longer symmetric in x, so a map
    # with its axes swapped or reversed would disagree with the named probes
    s = scene.load(SCENES / "plate3d.toml", ["resolution.dx=0.04", "time.end=0.0008", "plate.centre=[0.15, 0.8]"])
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    names = [pr.name for pr in s.probes]
    theory = series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)
    xm, xp = p[:, names.index("P1")].max(), p[:, names.index("P3")].max()
    assert abs(xm / xp - 1) > 0.05
    # 25 x 25 probes every plate_map_every steps; at the five named probes' positions the map reads what
    # they read, so its layout ([map, x, y], offsets) is the named probes' one
    map_times, steps, maps = sim.take_plate_maps()
    every = s.output.plate_map_every
    assert maps.shape == (len(steps), 25, 25) and np.all(steps % every == 0) and len(steps) >= 3
    rows = np.searchsorted(t, map_times)
    np.testing.assert_array_equal(t[rows], map_times)
    x_offsets, y_offsets = s.plate_map_offsets()
    for probe in s.probes:
        ix = int(np.argmin(np.abs(x_offsets - probe.position[0])))
        iy = int(np.argmin(np.abs(y_offsets - probe.position[1])))
        assert (x_offsets[ix], y_offsets[iy]) == pytest.approx(probe.position, abs=1e-12)
        np.testing.assert_allclose(maps[:, ix, iy], p[rows, names.index(probe.name)], rtol=1e-6,
                                   atol=1e-6 * theory, err_msg=probe.name)


def test_coarse_3d_piston_pressure_and_front_speed(cpu):
    from test_physics import check_piston
    check_piston("piston3d.toml")


def test_coarse_3d_hydrostatic_tank(cpu):
    from test_physics import check_hydrostatic
    check_hydrostatic("hydrostatic3d.toml")


def taichi_sph(*args):
    import subprocess
    import sys

    from conftest import ROOT
    return subprocess.run([sys.executable, "-m", "taichi_sph", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


@pytest.mark.quick
def test_bad_3d_scenes_are_refused_naming_the_key(tmp_path):
    """A probe off the plate and a plate larger than the tank: exit 2, the key named, before any run."""
    off_plate = tmp_path / "off_plate.toml"
    off_plate.write_text((SCENES / "plate3d.toml").read_text().replace("position = [0.1, 0.0]",
                                                                        "position = [0.2, 0.0]"))
    done = taichi_sph("run", str(off_plate), "--out", str(tmp_path / "x.h5"))
    assert done.returncode == 2 and "probes.P3.position = [0.2, 0.0]" in done.stderr, done.stderr
    assert "outside the plate" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "x.h5").exists()

    done = taichi_sph("run", "plate3d", "--set", "plate.depth=1.7", "--out", str(tmp_path / "x.h5"))
    assert done.returncode == 2 and "plate.depth = 1.7" in done.stderr and "tank.width" in done.stderr, done.stderr


def test_bad_camera_is_refused_naming_the_option(tmp_path):
    """An unknown camera, asked of a 2D run file (which has none), and the plate view of a scene
    without a plate: exit 2, the option named, nothing written."""
    file2d = tmp_path / "plate2d.h5"
    taichi_sph("run", "plate2d", "--set", "resolution.dx=0.04", "--set", "time.end=0.0002", "--out", str(file2d),
               "--quiet")
    done = taichi_sph("render", str(file2d), "--mode", "particles", "--camera", "top", "--out",
                      str(tmp_path / "m.mp4"))
    assert done.returncode == 2 and "--camera top" in done.stderr and "above, side, plate" in done.stderr
    assert not (tmp_path / "m.mp4").exists()

    still = tmp_path / "still3d.h5"
    done = taichi_sph("run", "hydrostatic3d", "--set", "resolution.dx=0.05", "--set", "time.end=0.0002", "--stills",
                      "0", "--mode", "particles", "--camera", "plate", "--out", str(still))
    assert done.returncode == 2 and "--camera plate: the scene has no plate" in done.stderr, done.stderr
    assert not still.exists()
