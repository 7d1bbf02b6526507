"""The splash measure (analysis/splash.py) on hand-built particle sets whose answer is known, and
the 3D plate through the splash: a coarse plate3d (dx = 0.04) to 30 ms after contact, run once
through the command line, read by report, the probe plot and the matrix commands."""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
from conftest import ROOT

from taichi_sph.analysis import matrix, reference_tables, splash
from taichi_sph.io.hdf5 import read_run
from taichi_sph.studies import matrix_report, sweep

DX = 0.01
SURFACE = 0.1
CENTRE, HALF = np.array([0.2, 0.2]), np.array([0.05, 0.05])  # a 0.1 m square plate over a 0.4 m square tank


def still_water() -> np.ndarray:
    """A 40 x 40 x 10 lattice of spacing DX: the top layer's centres DX/2 below SURFACE."""
    axes = [np.arange(40) * DX + DX / 2, np.arange(40) * DX + DX / 2, np.arange(10) * DX + DX / 2]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def hand_built_splash() -> np.ndarray:
    """Still water, plus: a sheet beside the plate's +x edge, 0.02-0.04 m beyond it, rising to
    0.04 m above the surface; a skirt 0.005 m high out to 0.08 m beyond the edge; one droplet
    0.2 m up over the far corner, with no neighbour."""
    sheet = [(x, y, SURFACE + z) for x in (0.27, 0.28, 0.29) for y in np.arange(0.15, 0.251, DX)
             for z in np.arange(0.005, 0.0401, 0.005)]
    skirt = [(x, y, SURFACE + 0.005) for x in np.arange(0.30, 0.331, DX) for y in np.arange(0.15, 0.251, DX)]
    droplet = [(0.05, 0.05, SURFACE + 0.2)]
    return np.vstack([still_water(), sheet, skirt, droplet])


@pytest.mark.quick
def test_splash_of_a_hand_built_set_with_a_known_answer():
    x = hand_built_splash()
    s = splash.measure(x, np.ones(len(x), bool), surface=SURFACE, centre=CENTRE, half_size=HALF, dx=DX, time=0.01)
    assert s.height_m == pytest.approx(0.04)  # the sheet's top; the droplet at 0.2 m is left out
    assert s.front_m == pytest.approx(0.04)  # the sheet's outer face (risen >= 0.02 m) beyond the edge at 0.25
    assert s.reach_m == pytest.approx(0.08)  # the skirt's outer end at 0.33
    assert s.droplets == 1
    assert s.lifted == 3 * 11 * 8 + 4 * 11 + 1
    assert s.time == 0.01

    # still water: nothing lifted; a retired particle (inactive) is not counted
    still = still_water()
    assert splash.measure(still, np.ones(len(still), bool), surface=SURFACE, centre=CENTRE, half_size=HALF,
                          dx=DX).lifted == 0
    active = np.ones(len(x), bool)
    active[-1] = False  # the droplet
    assert splash.measure(x, active, surface=SURFACE, centre=CENTRE, half_size=HALF, dx=DX).droplets == 0


@pytest.mark.quick
def test_splash_front_is_measured_from_the_nearest_edge_in_2d_and_over_corners_in_3d():
    # 2D: a column of water 0.03 m beyond the left edge (x = 0.15 - 0.03), 0.02 m high
    water2d = np.stack(np.meshgrid(np.arange(40) * DX + DX / 2, np.arange(10) * DX + DX / 2, indexing="ij"),
                       axis=-1).reshape(-1, 2)
    column = np.array([(0.12, SURFACE + z) for z in (0.005, 0.01, 0.015, 0.02)])
    x = np.vstack([water2d, column])
    s = splash.measure(x, np.ones(len(x), bool), surface=SURFACE, centre=CENTRE[:1], half_size=HALF[:1], dx=DX)
    assert (s.front_m, s.height_m, s.droplets) == (pytest.approx(0.03), pytest.approx(0.02), 0)
    # 3D: off a corner the distance beyond the square footprint is the larger of the two axes' (Chebyshev)
    corner = np.array([(0.28, 0.27, SURFACE + z) for z in (0.005, 0.01)])
    x = np.vstack([still_water(), corner])
    s = splash.measure(x, np.ones(len(x), bool), surface=SURFACE, centre=CENTRE, half_size=HALF, dx=DX)
    assert s.front_m == pytest.approx(0.03)


@pytest.mark.quick
def test_isolated_finds_points_with_no_neighbour_in_the_next_cells():
    points = np.array([[0.0, 0.0], [0.005, 0.0], [1.0, 1.0]])
    assert splash.isolated(points, points, 0.01).tolist() == [False, False, True]


# ----------------------------------------------------------------------------- plate3d through the splash

COARSE_3D = ["resolution.dx=0.04"]  # 40 x 40 x 8 = 12,800 particles, 30 ms after contact in ~20 s


@pytest.fixture(scope="module")
def run3d(tmp_path_factory):
    """The shipped plate3d at dx = 0.04 to its end, 30 ms after contact, through the command line."""
    out = tmp_path_factory.mktemp("plate3d") / "plate3d.h5"
    sets = [a for s in COARSE_3D for a in ("--set", s)]
    done = subprocess.run([sys.executable, "-m", "taichi_sph", "run", "plate3d", *sets, "--out", str(out), "--quiet"],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    return out


def test_plate3d_runs_through_the_splash(run3d):
    run = read_run(run3d)
    assert run.attrs["status"] == "complete"
    assert run.time[-1] >= 0.03
    # the seed's instants have frames of their own (output.frame_times), within one step of them
    frame_times = run.frame_times()
    for t in (0.0, 0.0096, 0.028):
        assert np.min(np.abs(frame_times - t)) < float(run.attrs["acoustic_dt"]) * 2, (t, frame_times)
    peaks = {name: p.max() for name, p in run.probes.items()}
    edges = np.array([peaks[n] for n in ("P1", "P3", "Y1", "Y3")])
    assert peaks["P2"] > edges.max()  # the centre feels more than the probes 0.025 m in from the edges
    assert edges.max() / edges.min() - 1 < 0.005  # the symmetric case: the four agree within 0.5 %

    # the spray rises above the still surface and moves outward between two times
    early, late = splash.splash_report(run, [0.024, 0.03])
    assert 0 < early["height_m"] < late["height_m"]
    assert 0 < early["reach_m"] < late["reach_m"]
    assert early["front_m"] <= late["front_m"]


def test_report_json_gives_the_splash_with_its_definition_and_the_probe_plot(run3d, tmp_path):
    png = tmp_path / "probes.png"
    done = subprocess.run([sys.executable, "-m", "taichi_sph", "report", str(run3d), "--json", "--times", "0,0.028",
                           "--probes-plot", str(png)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    frames = out["splash"]["frames"]
    assert [f["asked_time"] for f in frames] == [0.0, 0.028]
    assert frames[0]["lifted"] == 0 and frames[1]["height_m"] > 0
    assert all(word in out["splash"]["definition"] for word in ("front", "reach", "height", "droplets", "z0"))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a bad time list is refused, naming the option
    bad = subprocess.run([sys.executable, "-m", "taichi_sph", "report", str(run3d), "--times", "0,soon"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "--times 0,soon" in bad.stderr


def test_sweep_and_matrix_report_take_the_3d_scene_by_name(tmp_path):
    """Two tiny 3D cases through sweep (the scene by its name, as run takes it) and matrix-report:
    the gauge-line probes P1-P3 are read beside the experiment's columns."""
    results = sweep.run_matrix(tmp_path, velocities=(4.0,), aerations=(0.0, 0.0078), jobs=1, scene="plate3d",
                               extra_overrides=["resolution.dx=0.04", "time.end=0.001", "output.frame_every=0"])
    assert [r.ok for r in results] == [True, True], [r.record() for r in results]
    files = sorted(tmp_path.glob("plate3d_*.h5"))
    assert len(files) == 2
    with h5py.File(files[0], "r") as f:
        assert int(f["scene"].attrs["scene.dim"]) == 3
    report = matrix_report.read_report([str(p) for p in files], reference=reference_tables.load_reference(None))
    text = matrix.write_report(report, tmp_path / "report")
    assert "experiment" in text and "P2" in text
    peaks = (tmp_path / "report" / "peaks.csv").read_text()
    assert "experiment" in peaks.splitlines()[0]


# ----------------------------------------------------------------------------- the top view framed on the plate


def test_plate_view_from_above_frames_the_plate_with_the_bar_clear():
    """camera = plate, coloured by height: the plate at the plot's centre, the water around it,
    nothing drawn beyond the plate and one plate width of water on each side (the tank is wider),
    and the colour bar where the layout puts it."""
    import time

    from taichi_sph.config import scene as scene_mod
    from taichi_sph.platform import backend
    from taichi_sph.render import FrameOptions, Renderer
    from taichi_sph.render.colours import BACKGROUND
    from taichi_sph.sph.solver import Simulation

    s = scene_mod.from_dict(dict(
        scene=dict(name="tank3d", dim=3), tank=dict(length=1.0, width=1.0, water_depth=0.3, height=0.5),
        resolution=dict(dx=0.05), fluid=dict(c0=40.0),
        plate=dict(width=0.2, depth=0.2, thickness=0.02, velocity=1.0, gap=0.03), time=dict(end=0.01)))
    backend.init("cpu")
    size = (320, 200)
    with Renderer(Simulation(s), FrameOptions(size=size, mode="particles", camera="plate", colour_by="height")) as r:
        lay = r.layout
        cx, cy = lay.plot.x0 + lay.plot.width // 2, size[1] - (lay.plot.y0 + lay.plot.height // 2)
        for _ in range(16):  # lavapipe may return a process's first 3D frames without the mesh (test_render)
            image = r.render()
            window = image[cy - 4:cy + 5, cx - 4:cx + 5].astype(int)
            if ((window[..., 0] > 150) & (window[..., 1] < 80) & (window[..., 2] < 80)).mean() > 0.5:
                break
            time.sleep(0.1)
        low, high = r.drawn_range
    assert (low, high) == (0.0, pytest.approx(0.04))  # the height range: 0 to a fifth of the plate's width
    assert ((window[..., 0] > 150) & (window[..., 1] < 80) & (window[..., 2] < 80)).mean() > 0.5, "the plate"
    # a plate half width (0.1 m) plus half a plate width (0.1 m) out from the centre: water, not background
    half_plot = lay.plot.height / 2
    water = image[cy, cx + int(0.75 * half_plot)]  # 0.45 m from the centre in a 0.6 m framed span: beyond the plate
    assert not np.array_equal(water, BACKGROUND) and water[0] < 150, water
    # the plot area's left edge (0.3 m framed each side, the plot wider than tall): past the footprint, empty
    assert np.array_equal(image[cy, lay.plot.x0 + 2], np.asarray(BACKGROUND, np.uint8))
    # the colour bar: painted, not covered by water
    bar = image[size[1] - (lay.bar.y0 + lay.bar.height // 2), lay.bar.x0 + lay.bar.width // 2]
    assert not np.array_equal(bar, BACKGROUND)
