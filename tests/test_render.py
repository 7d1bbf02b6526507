"""Tests of taichi_sph.render: frames, movies, stills, the live view and the renderer's errors.

Frames are read back as numbers: a pixel's colour is decoded through the colormap into a
pressure and compared with the analytic hydrostatic field; the plate's colour is looked for
where the plate is. Cases are tiny (dx = 0.04..0.05 m, frames of a few hundred pixels) so the
file runs in a few minutes on two cores with Mesa's software Vulkan driver (lavapipe).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from taichi_sph.config import scene as scene_mod
from taichi_sph.platform import backend

ROOT = Path(__file__).resolve().parents[1]
HYDRO2D = ROOT / "scenes" / "hydrostatic2d.toml"
PLATE2D = ROOT / "scenes" / "plate2d.toml"
HYDRO_SET = ["resolution.dx=0.05"]
PLATE_SET = ["resolution.dx=0.04", "tank.length=2.0"]  # 50 x 25 particles; the plate at x = 1 m
SMALL = (240, 180)


def hydro_scene(extra=()):
    return scene_mod.load(HYDRO2D, HYDRO_SET + list(extra))


def plate_scene():
    return scene_mod.load(PLATE2D, PLATE_SET)


def tiny_3d_scene():
    """12 x 8 x 6 particles at dx = 0.05 m, under a 0.2 m square plate just above the water."""
    return scene_mod.from_dict(dict(
        scene=dict(name="tiny3d", dim=3), tank=dict(length=0.6, width=0.4, water_depth=0.3, height=0.5),
        resolution=dict(dx=0.05), fluid=dict(c0=40.0),
        plate=dict(width=0.2, depth=0.2, thickness=0.02, velocity=1.0, gap=0.03), time=dict(end=0.01)))


def simulation(scene, arch="cpu"):
    from taichi_sph.sph.solver import Simulation

    backend.init(arch)
    return Simulation(scene)


def render(scene, arch="cpu", **options):
    """One frame of the scene's initial state."""
    from taichi_sph.render import FrameOptions, Renderer

    sim = simulation(scene, arch)
    with Renderer(sim, FrameOptions(size=options.pop("size", SMALL), **options)) as r:
        return r.render(), r


def assert_not_blank(image: np.ndarray) -> None:
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    colours = np.unique(image.reshape(-1, 3), axis=0)
    assert len(colours) > 20, f"a nearly uniform frame: {len(colours)} colours"
    assert image.std() > 10


def colour_bytes(colour) -> np.ndarray:
    return np.asarray(colour, dtype=np.uint8)


def needs_backend(arch):
    if not backend.available(arch):
        pytest.skip(f"backend {arch} is not available here")


# ------------------------------------------------------------------------------ user input


@pytest.mark.quick
def test_option_parsers_name_the_option_and_value():
    from taichi_sph.cli import UsageError
    from taichi_sph.render import options as o

    assert o.parse_size("641x479") == (642, 480)  # rounded up to even for yuv420p
    assert o.parse_range_bar("0,20") == (0.0, 2e6)
    assert o.parse_times("0.019,0.01") == (0.01, 0.019)
    for call, text, option in ((o.parse_size, "12x", "--size"), (o.parse_size, "10x10", "--size"),
                               (o.parse_range_bar, "5,1", "--range"), (o.parse_range_bar, "a,b", "--range"),
                               (o.parse_times, "0.1,-1", "--stills"), (o.parse_region, "1,2,3", "--region"),
                               (o.parse_fps, "0", "--fps")):
        with pytest.raises(UsageError) as err:
            call(text)
        message = str(err.value)
        assert message.startswith(f"{option} {text}") and "\n" not in message


@pytest.mark.quick
def test_default_ranges_and_regions():
    from taichi_sph.render.options import default_pressure_range, default_region, impact_pressure

    plate = scene_mod.load(PLATE2D)
    assert default_pressure_range(plate) is None  # each frame's own (tests/test_render_pressure_field.py)
    assert impact_pressure(plate) == pytest.approx(1000 * 350 * 4 * (1 + 8 / 350))
    # the whole water column under the plate: the floor (z = 0) and the domain top in view
    assert default_region(plate) == pytest.approx((2.5, 3.5, -0.03 * 1.3, 1.3))
    hydro = scene_mod.load(HYDRO2D)
    assert default_pressure_range(hydro) == pytest.approx((0.0, 1000 * 9.81 * 0.5))
    x0, x1, z0, z1 = default_region(hydro)
    assert x0 < 0 < 1.0 < x1 and z0 < 0 and z1 == 0.7  # the whole tank, walls and floor showing
    # a dam break: each frame's own pressure range, speeds up to Ritter's front 2 sqrt(g H)
    from taichi_sph.render.options import default_speed_range
    dam = scene_mod.load(ROOT / "scenes" / "dambreak2d.toml")
    assert default_pressure_range(dam) is None
    assert default_speed_range(dam) == pytest.approx((0.0, 2 * (9.81 * 0.3) ** 0.5))
    assert default_speed_range(hydro) == pytest.approx((0.0, (9.81 * 0.5) ** 0.5))


def test_cli_errors_are_one_line(tmp_path):
    """A missing file and a bad --size end with one line on stderr and status 2, no traceback."""
    for argv in (["render", str(tmp_path / "missing.h5")],
                 ["render", str(tmp_path / "missing.h5"), "--size", "big"]):
        done = subprocess.run([sys.executable, "-m", "taichi_sph.render", *argv], capture_output=True, text=True,
                              cwd=ROOT, timeout=120)
        lines = [ln for ln in done.stderr.splitlines() if ln.startswith("taichi-sph")]
        assert done.returncode == 2, done.stderr
        assert "Traceback" not in done.stderr and len(lines) == 1
        assert ("--size big" in lines[0]) if "--size" in argv else ("missing.h5" in lines[0])


# ------------------------------------------------------------------------------ 2D frames


@pytest.mark.parametrize("arch", ["cpu", "vulkan"])
def test_still_tank_contours_match_hydrostatic_pressure(arch):
    """Pixel colours decode to p = rho0 g (H - z) through the water column, 0 at the top and
    rho0 g H at the floor; above the water is background, below the floor is wall."""
    from taichi_sph.render.colours import BACKGROUND, WALL

    needs_backend(arch)
    s = hydro_scene()
    image, r = render(s, arch)
    assert_not_blank(image)
    lay, cmap = r.layout, r.colormap
    p_max = 1000 * 9.81 * 0.5
    assert r.options.pressure_range == pytest.approx((0.0, p_max))
    x = 0.5  # mid-tank, away from the wall ghosts
    heights = np.linspace(0.03, 0.47, 12)
    rows = [lay.image_index(x, z) for z in heights]
    decoded, distance = cmap.decode(np.array([image[i, j] for i, j in rows]))
    assert np.all(distance < 6), "water pixels are colormap colours"
    expected = (0.5 - heights) / 0.5
    assert np.abs(decoded - expected).max() < 0.08, np.c_[heights, decoded, expected]
    # the ends of the range: the floor reads close to rho0 g H, the surface close to 0
    floor, surface = cmap.decode(image[lay.image_index(x, 0.01)])[0], cmap.decode(image[lay.image_index(x, 0.49)])[0]
    assert floor > 0.9 and surface < 0.1
    # above the water (more than a kernel support) is background; below the floor is wall
    for z in (0.5 + 2.1 * s.h, 0.69):
        assert np.array_equal(image[lay.image_index(x, z)], colour_bytes(BACKGROUND))
    assert np.array_equal(image[lay.image_index(x, -0.01)], colour_bytes(WALL))


def test_frame_orientation_is_top_row_first():
    """Independently of the layout's own maps: the floor is in the bottom rows, pressure grows
    downwards, the colour bar is on the right with its high end at the top."""
    from taichi_sph.render.colours import WALL

    image, r = render(hydro_scene())
    h, w, _ = image.shape
    assert (h, w) == (SMALL[1], SMALL[0])
    column = image[:, r.layout.plot.x0 + r.layout.plot.width // 2]
    assert np.array_equal(column[h - 2 - r.layout.plot.y0], colour_bytes(WALL))  # floor at the plot's bottom
    cmap = r.colormap
    water = [i for i in range(h) if cmap.decode(column[i])[1] < 3 and not np.array_equal(column[i], column[0])]
    t = cmap.decode(column[water])[0]
    assert len(water) > 20 and np.all(np.diff(t) >= -0.02) and t[-1] - t[0] > 0.8  # increases downwards
    bar_x = (r.layout.bar.x0 + r.layout.bar.x1) // 2
    assert bar_x > w * 0.7
    top, bottom = h - r.layout.bar.y1 + 1, h - r.layout.bar.y0 - 2
    assert cmap.decode(image[top, bar_x])[0] > 0.95 and cmap.decode(image[bottom, bar_x])[0] < 0.05


@pytest.mark.parametrize("mode", ["contour", "particles"])
def test_plate_is_drawn_where_it_is(mode):
    """Plate-coloured pixels at the plate's position at two times, none beside it."""
    from taichi_sph.render import FrameOptions, Renderer
    from taichi_sph.render.colours import PLATE

    s = plate_scene()
    sim = simulation(s)
    plate = colour_bytes(PLATE)
    half, thick = s.plate_half_size[0], 2 * s.plate_half_size[-1]
    first_title = None
    with Renderer(sim, FrameOptions(size=(320, 240), mode=mode)) as r:
        for t in (0.0, 0.02):  # the plate moves down with time (through the particles here: fine for drawing)
            state = sim.state()
            sim.set_state(state["position"], state["velocity"], state["density"], state["tag"], time=t, step=0)
            image = r.render()
            assert_not_blank(image)
            bottom = s.plate_bottom(t)
            for dx in (-0.8 * half, 0.0, 0.8 * half):
                assert np.array_equal(image[r.layout.image_index(1.0 + dx, bottom + thick / 2)], plate), (t, dx)
            for x, z in ((1.0 + 1.5 * half, bottom + thick / 2), (1.0, bottom + thick + 0.05)):
                assert not np.array_equal(image[r.layout.image_index(x, z)], plate), (t, x, z)
            if mode == "contour" and t > 0:  # the frame shows the time it was drawn at
                assert not np.array_equal(image[:r.layout.font_px * 2], first_title)
            first_title = image[:r.layout.font_px * 2].copy()


def test_particles_coloured_by_speed_and_parked_when_retired():
    from taichi_sph.render import FrameOptions, Renderer
    from taichi_sph.sph.particles import RETIRED

    s = hydro_scene()
    sim = simulation(s)
    st = sim.state()
    velocity = np.zeros_like(st["velocity"])
    velocity[:, 0] = np.where(st["position"][:, 0] > 0.5, 2.0, 0.0)  # the right half moves at sqrt(g H) ~ 2.2
    tag = st["tag"].copy()
    tag[st["position"][:, 0] < 0.2] = RETIRED  # the left strip is gone
    sim.set_state(st["position"], velocity, st["density"], tag, time=0.0, step=0)
    with Renderer(sim, FrameOptions(size=SMALL, mode="particles", colour_by="speed")) as r:
        image = r.render()
        assert_not_blank(image)
        at = r.layout.image_index  # particle centres sit at (k + 1/2) dx
        t_right, t_left = r.colormap.decode(np.array([image[at(0.775, 0.275)], image[at(0.375, 0.275)]]))[0]
        assert t_right == pytest.approx(2.0 / np.sqrt(9.81 * 0.5), abs=0.02) and t_left < 0.01
        assert r.colormap.decode(image[at(0.075, 0.275)])[1] > 20  # retired: no dot there


# ------------------------------------------------------------------------------ movies, stills, files


@pytest.fixture(scope="module")
def hydro_run(tmp_path_factory):
    """A 0.02 s still-tank run with a movie hook: (h5 path, movie path, hook, sim)."""
    from taichi_sph.io.runner import run
    from taichi_sph.render import movie_hook

    out = tmp_path_factory.mktemp("run")
    overrides = HYDRO_SET + ["time.end=0.02", "output.frame_every=0.005"]
    s = scene_mod.load(HYDRO2D, overrides)
    sim = simulation(s)
    hook = movie_hook(sim, out / "hydro.mp4", fps=12, size=(161, 120), every_seconds=0.004, stills=[0.01, 0.019, 5.0])
    try:
        run(s, out / "hydro.h5", progress=False, on_step=hook, sim=sim, overrides=overrides)
    finally:
        hook.close()
    return out / "hydro.h5", out / "hydro.mp4", hook, sim


def read_movie(path):
    import imageio.v2 as imageio

    reader = imageio.get_reader(path)
    try:
        frames = [f for f in reader]
        return frames, reader.get_meta_data()
    finally:
        reader.close()


def test_movie_writer_keeps_count_size_and_fps(tmp_path):
    from taichi_sph.render import MovieWriter

    writer = MovieWriter(tmp_path / "m.mp4", fps=12, size=(162, 120))
    for k in range(7):
        image = np.zeros((120, 162, 3), np.uint8)
        image[:, 20 * k:20 * k + 20] = 255  # a bar that moves right, frame by frame
        writer.append(image)
    writer.close()
    frames, meta = read_movie(tmp_path / "m.mp4")
    assert len(frames) == 7 and frames[0].shape == (120, 162, 3) and meta["fps"] == 12
    assert frames[3][:, 60:80].mean() > 200 and frames[3][:, 100:120].mean() < 50  # frame order and orientation


def test_hook_writes_a_frame_per_interval_and_the_stills(hydro_run):
    """Frames at t = 0, 0.004, ..., 0.02 (6), at the even size of 162 x 120; stills at 0.01
    and 0.019, and none for t = 5 s (after the end)."""
    h5, movie, hook, sim = hydro_run
    frames, meta = read_movie(movie)
    expected = 1 + int(np.floor(sim.time / 0.004 + 1e-9))
    assert sim.time >= 0.02 and len(frames) == hook.frames_written == expected == 6
    assert frames[0].shape == (120, 162, 3) and meta["fps"] == 12
    assert_not_blank(frames[-1])
    stills = sorted(p.name for p in movie.parent.glob("hydro_t*.png"))
    assert stills == ["hydro_t0.0100.png", "hydro_t0.0190.png"]


def test_run_options_make_a_hook(tmp_path):
    """`run --movie ... --stills ...` as cli.py wires it: add_run_options + hook_from_args."""
    import argparse

    from taichi_sph.cli import UsageError
    from taichi_sph.render.commands import add_run_options, hook_from_args

    parser = argparse.ArgumentParser()
    parser.add_argument("--out")
    add_run_options(parser)
    sim = simulation(hydro_scene())
    assert hook_from_args(parser.parse_args([]), sim) is None
    movie = tmp_path / "m.mp4"
    args = parser.parse_args(["--movie", str(movie), "--stills", "0", "--size", "160x120", "--fps", "10",
                              "--movie-every", "1e-4", "--range", "0,0.05", "--mode", "particles"])
    hook = hook_from_args(args, sim)
    try:
        assert hook.renderer.options.pressure_range == (0.0, 5e3) and hook.renderer.options.mode == "particles"
        hook(sim)
    finally:
        hook.close()
    assert hook.frames_written == 1 and (tmp_path / "m_t0.0000.png").exists()
    for bad in (["--movie", str(tmp_path / "m.avi")], ["--stills", "x"], ["--movie", str(movie), "--size", "9x9"],
                ["--movie", str(movie), "--movie-every", "-1"]):
        with pytest.raises(UsageError) as err:
            hook_from_args(parser.parse_args(bad), sim)
        assert bad[-1] in str(err.value)


def test_render_file_rerenders_every_stored_frame(hydro_run, tmp_path):
    import imageio.v2 as imageio

    from taichi_sph.io.hdf5 import read_run
    from taichi_sph.render import FrameOptions, render_file

    h5 = hydro_run[0]
    stored = len(read_run(h5).frame_keys)
    result = render_file(h5, tmp_path / "re.mp4", fps=5, size=(160, 120), stills=[0.01])
    frames, _ = read_movie(tmp_path / "re.mp4")
    assert stored == 5 and result["frames"] == len(frames) == stored
    assert result["stills"] == [str(tmp_path / "re_t0.0100.png")]
    folder = render_file(h5, tmp_path / "pngs", size=(160, 120), options=FrameOptions(mode="particles"))
    pngs = sorted((tmp_path / "pngs").glob("frame_*.png"))
    assert folder["frames"] == len(pngs) == stored
    assert_not_blank(imageio.imread(pngs[-1])[:, :, :3])


def test_memory_stays_flat_over_300_frames():
    """GGUI caches staging buffers per field object; a renderer that reallocated per frame
    would grow by ~0.3 MB a frame here (~90 MB in all). 300 frames may add at most 8 MB of
    resident memory (measured: 0 MB)."""
    from taichi_sph.render import FrameOptions, Renderer

    def rss_mb():
        with open("/proc/self/status") as fh:
            return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS")) / 1024

    sim = simulation(hydro_scene())
    with Renderer(sim, FrameOptions(size=(160, 120))) as r:
        for k in range(30):  # warm-up: kernels compiled, caches filled
            r.render(mode=("contour", "particles")[k % 2])
        before = rss_mb()
        for k in range(300):
            r.render(mode=("contour", "particles")[k % 2])
        growth = rss_mb() - before
    assert growth < 8, f"resident memory grew by {growth:.1f} MB over 300 frames"


# ------------------------------------------------------------------------------ 3D


def plate_covers(image, cx, cy) -> float:
    """Fraction of plate-red pixels in a 9 x 9 window around (cx, cy) (a window, not one
    pixel: lavapipe's depth test lets a dot through at times)."""
    window = image[cy - 4:cy + 5, cx - 4:cx + 5].astype(int)
    return float(((window[..., 0] > 150) & (window[..., 1] < 80) & (window[..., 2] < 80)).mean())


def test_3d_views_from_above_and_from_the_side():
    from taichi_sph.render import FrameOptions, Renderer

    sim = simulation(tiny_3d_scene())
    with Renderer(sim, FrameOptions(size=SMALL, mode="particles")) as r:
        cx, cy = r.layout.plot.x0 + r.layout.plot.width // 2, SMALL[1] - (r.layout.plot.y0 + r.layout.plot.height // 2)
        # In cold CI runs (never when reproduced by hand), lavapipe returned the first 3D
        # frames of a process without the plate's mesh: one or two frames twice, all four of
        # four once (2026-12-21, the window at the centre all background). The view is judged
        # on the first of up to sixteen identical frames that has it; a renderer that never
        # draws the plate still fails.
        frames = []
        for _ in range(16):
            frames.append(r.render(camera="above"))
            if plate_covers(frames[-1], cx, cy) > 0.5:
                break
            time.sleep(0.1)  # a miss: give the driver a moment before the next frame
        above, side = frames[-1], r.render(camera="side")
    for image in (above, side):
        assert_not_blank(image)
    assert np.abs(above.astype(int) - side.astype(int)).mean() > 10, "the two views are different pictures"
    # the plate, seen from above, covers the tank's centre
    assert plate_covers(above, cx, cy) > 0.5, f"from above, the plate covers the tank's centre ({len(frames)} frames)"


def test_3d_pressure_slice_through_the_plate_centre():
    """The slice y = plate centre: colours decode to rho0 g (H - z), the plate's section is
    drawn where it is, background above the water."""
    from taichi_sph.render import FrameOptions, Renderer
    from taichi_sph.render.colours import BACKGROUND, PLATE

    s = tiny_3d_scene()
    sim = simulation(s)
    p_floor = 1000 * 9.81 * 0.3
    with Renderer(sim, FrameOptions(size=SMALL, mode="contour", pressure_range=(0.0, p_floor))) as r:
        image = r.render()
        lay = r.layout
    assert_not_blank(image)
    heights = np.array([0.03, 0.15, 0.27])
    decoded, distance = r.colormap.decode(np.array([image[lay.image_index(0.1, z)] for z in heights]))
    assert np.all(distance < 6) and np.abs(decoded - (0.3 - heights) / 0.3).max() < 0.1, decoded
    assert np.array_equal(image[lay.image_index(0.3, s.plate_bottom0 + 0.01)], colour_bytes(PLATE))
    assert np.array_equal(image[lay.image_index(0.1, 0.45)], colour_bytes(BACKGROUND))


def test_3d_frames_follow_the_simulation():
    """After a few steps of the plate entering the water, the slice shows the plate lower and
    the frames change. A blow-up of the 3D solver fails the test (BlowUp propagates)."""
    from dataclasses import replace

    from taichi_sph.render import FrameOptions, Renderer
    from taichi_sph.render.colours import PLATE

    s = tiny_3d_scene()
    s = replace(s, plate=replace(s.plate, gap=0.0))
    sim = simulation(s)
    with Renderer(sim, FrameOptions(size=SMALL)) as r:
        before = r.render()
        for _ in range(12):
            sim.step()
        after, above = r.render(), r.render(mode="particles")
        lay = r.layout
    assert_not_blank(after)
    assert_not_blank(above)
    bottom = s.plate_bottom(sim.time)
    assert bottom < s.plate_bottom0 - 0.002
    assert np.array_equal(after[lay.image_index(0.3, bottom + 0.004)], colour_bytes(PLATE))
    assert np.abs(after.astype(int) - before.astype(int)).mean() > 1


# ------------------------------------------------------------------------------ live view and errors


def test_view_keys():
    from taichi_sph.render.live import ViewState, apply_key

    s = ViewState()
    s = apply_key(s, " ", 3)
    assert s.paused
    s = apply_key(s, "s", 3)
    assert s.paused and s.step_once
    s = apply_key(apply_key(apply_key(s, "c", 3), "c", 3), "c", 3)
    assert s.look == 0
    assert apply_key(s, "r", 3).reset and apply_key(s, "Escape", 3).quit and apply_key(s, "x", 3) == s


@pytest.fixture
def display():
    """DISPLAY of a running X server: the session's, or an Xvfb started here (and stopped)."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    if not shutil.which("Xvfb"):
        pytest.skip("no DISPLAY and no Xvfb to make one")
    number = next(n for n in range(90, 190) if not Path(f"/tmp/.X11-unix/X{n}").exists()
                  and not Path(f"/tmp/.X{n}-lock").exists())
    server = subprocess.Popen(["Xvfb", f":{number}", "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 20
        while not Path(f"/tmp/.X11-unix/X{number}").exists():
            if server.poll() is not None or time.time() > deadline:
                pytest.skip("Xvfb did not start")
            time.sleep(0.1)
        yield f":{number}"
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_view_runs_in_a_window_and_saves_a_screenshot(display, tmp_path):
    """The installed `taichi-sph view` command (the console script a user types, not
    `python -m taichi_sph.render`) opens its window under Xvfb, shows 3 frames and saves one."""
    import imageio.v2 as imageio

    from taichi_sph.render.colours import decode

    command = Path(sys.executable).with_name("taichi-sph")
    assert command.is_file(), f"the console script {command} is installed with the package"
    shot = tmp_path / "view.png"
    env = dict(os.environ, DISPLAY=display)
    done = subprocess.run([str(command), "view", str(HYDRO2D), *sum(
        (["--set", s] for s in HYDRO_SET), []), "--max-frames", "3", "--screenshot", str(shot), "--size", "320x240"],
        capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "3 frames" in done.stdout
    image = imageio.imread(shot)[:, :, :3]
    assert image.shape == (240, 320, 3)
    assert_not_blank(image)
    assert np.mean(decode(image.reshape(-1, 3))[1] < 4) > 0.3, "a third of the window is pressure colours"


def test_no_vulkan_driver_is_a_clear_error(tmp_path):
    """With the Vulkan loader pointed at no driver, making a frame fails with NoVulkanError
    naming what to install, and the CLI prints it as one line (status 2)."""
    empty = tmp_path / "no_driver.json"
    empty.write_text("{}")
    env = dict(os.environ, VK_ICD_FILENAMES=str(empty), VK_DRIVER_FILES=str(empty))
    code = ("import sys; from taichi_sph.platform import backend; from taichi_sph.config import scene\n"
            "from taichi_sph.sph.solver import Simulation\n"
            "from taichi_sph.render import Renderer, NoVulkanError\n"
            f"backend.init('cpu'); sim = Simulation(scene.load({str(HYDRO2D)!r}, {HYDRO_SET!r}))\n"
            "try:\n    Renderer(sim)\nexcept NoVulkanError as e:\n    print('NoVulkanError:', e); sys.exit(7)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=120)
    assert done.returncode == 7, done.stdout + done.stderr
    assert "mesa-vulkan-drivers" in done.stdout and "GPU" in done.stdout


# ------------------------------------------------------------------------------ the plate map


def map_value_at(image, layout, panel, fx, fy, value_range):
    """Pressure decoded from the frame at fractions (fx, fy) of the face in a panel."""
    from taichi_sph.render.colours import decode

    row, col = layout.pixel_of_point(panel, fx, fy)
    t, distance = decode(image[row, col])
    assert distance < 2, f"pixel ({row}, {col}) is not a colormap colour: {image[row, col]}"
    return value_range[0] + float(t) * (value_range[1] - value_range[0])


@pytest.mark.parametrize("shape", [(5, 4), (7,)])
def test_plate_map_frames_show_each_point_and_the_running_peak(shape):
    """Over each map point's centre the frame shows that point's pressure, x across and y up,
    in the 'now' panel and the 'peak so far' panel; a swapped axis or panel would fail."""
    from taichi_sph.render.plate_map_view import PlateMapRenderer

    backend.init("cpu")
    grids = np.meshgrid(*[np.arange(n, dtype=float) for n in shape], indexing="ij")
    now = 1e5 * (3.0 * grids[0] + (0.5 * grids[1] if len(shape) == 2 else 0.0))  # Pa: x weighs 6x y
    peak = now[::-1].copy()  # a different map in the second panel
    value_range = (0.0, 2e6)
    half = (0.125, 0.1)[:len(shape)]
    with PlateMapRenderer(shape, half, size=(400, 240), pressure_range=value_range) as r:
        image = r.render(now, peak, 1.25e-4)
        lay = r.layout
    assert image.shape == (240, 400, 3)
    step = (value_range[1] - value_range[0]) / 255
    for index in np.ndindex(*shape):
        fx = (index[0] + 0.5) / shape[0]
        fy = (index[1] + 0.5) / shape[1] if len(shape) == 2 else 0.5
        assert map_value_at(image, lay, 0, fx, fy, value_range) == pytest.approx(now[index], abs=step)
        assert map_value_at(image, lay, 1, fx, fy, value_range) == pytest.approx(peak[index], abs=step)


def test_plate_map_frames_pick_every_map_or_a_spread_with_the_peak():
    from taichi_sph.render.plate_map_view import frame_indices

    assert frame_indices(50, 7, 200).tolist() == list(range(50))
    picked = frame_indices(5000, 1234, 200)
    assert 1234 in picked and picked[0] == 0 and picked[-1] == 4999 and len(picked) <= 201
    assert np.all(np.diff(picked) > 0)
