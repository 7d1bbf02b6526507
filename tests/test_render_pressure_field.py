"""The default pressure colour range shows the field that is there (taichi_sph/render/ranges.py).

The physics check: a plate hits still water 2 m deep (coarse: dx = 0.04 m, 50 x 50 particles)
and the pressure pulse it launches travels down at the sound speed. In the still at
t = 4 ms the frame's pixels, read back through the colormap down the column under the plate
centre, show the pulse's front at c0 t = 1.40 m below the surface, and the pulse spans a
good part of the colour scale. With the fixed range that was the default before
(0 .. rho0 c0 V (1 + 2V/c0) = 14.3 bar) the same pulse, about 2 bar by then, spans a tenth
of the scale: the picture is one flat colour and the check fails.

Runs on cpu and, where a driver is, on Taichi's Vulkan backend (Mesa's lavapipe here); GGUI
needs Vulkan for either. About half a minute on two cores.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_sph.config import scene as scene_mod
from taichi_sph.platform import backend

ROOT = Path(__file__).resolve().parents[1]
PLATE2D = ROOT / "scenes" / "plate2d.toml"
DEPTH = 2.0  # m: the floor is far enough that the front is still on its way down at T_STILL
DEEP = ["resolution.dx=0.04", "tank.length=2.0", f"tank.water_depth={DEPTH}", "tank.height=2.3",
        "time.end=0.005"]
T_STILL = 0.004  # s: the front is c0 t = 1.40 m down, 0.6 m above the floor
SIZE = (400, 300)
VISIBLE = 0.25  # a front is visible when the pulse behind it spans this share of the colour scale
# Where the front is: the half-height point of the pulse's leading edge lies within this
# distance of c0 t. The kernel (h = 0.052 m) spreads the edge over about 2h; the plate has
# moved V t = 0.016 m; a pixel is 0.009 m. Measured: 0.01 m. A sound speed 10 % off moves
# the front by 0.14 m.
FRONT_TOLERANCE = 0.08  # m


# ------------------------------------------------------------------------------ the range rules


@pytest.mark.quick
def test_nice_ceil_rounds_up_to_round_numbers():
    from taichi_sph.render.ranges import nice_ceil

    assert nice_ceil(0.3817e5) == pytest.approx(0.4e5)
    assert nice_ceil(1e5) == pytest.approx(1e5)
    assert nice_ceil(1.01e5) == pytest.approx(1.2e5)
    assert nice_ceil(9.3e-3) == pytest.approx(1e-2)
    for value in np.geomspace(1e-3, 1e7, 97):  # never below the value, at most a third above it
        assert value <= nice_ceil(value) <= 4 / 3 * value * (1 + 1e-12)


@pytest.mark.quick
def test_frame_range_follows_the_field_not_its_outliers():
    from taichi_sph.render.ranges import MIN_SPAN, field_range

    calm = np.linspace(0.0, 3800.0, 10_000)  # a hydrostatic-like field, 0 .. 38 mbar
    spiky = np.r_[calm, np.full(40, 1.5e6)]  # 0.4 % of the pixels at 15 bar (an edge jet)
    assert field_range(calm) == pytest.approx((0.0, 4000.0))
    assert field_range(spiky) == pytest.approx((0.0, 4000.0))
    # tension beyond a tenth of the compression: symmetric about 0, so mid-bar is p = 0
    assert field_range(np.linspace(-3e4, 0.9e5, 10_000)) == pytest.approx((-1e5, 1e5))
    assert field_range(np.linspace(-0.9e5, 3e4, 10_000)) == pytest.approx((-1e5, 1e5))
    # a trace of tension (5 %) does not halve the colours left for the compression
    assert field_range(np.linspace(-5e3, 1e5, 10_000)) == pytest.approx((0.0, 1e5))
    assert field_range(np.array([np.nan])) == (0.0, MIN_SPAN)
    assert field_range(np.zeros(10)) == (0.0, MIN_SPAN)


@pytest.mark.quick
def test_movie_range_follows_the_field_without_flicker():
    """A movie's range takes a stronger field at once and lets go of a weaker one by half
    every HALF_LIFE_FRAMES frames, never faster; it settles on the weaker field's own range."""
    from taichi_sph.render.ranges import HALF_LIFE_FRAMES, MovieRange, field_range

    movie = MovieRange()
    strong, weak = np.linspace(0, 1e6, 1000), np.linspace(0, 1e5, 1000)
    assert movie.choose(strong) == pytest.approx(field_range(strong, nice=False))
    highs = [movie.choose(weak)[1] for _ in range(int(4 * HALF_LIFE_FRAMES))]
    n = int(HALF_LIFE_FRAMES)
    assert highs[n - 1] == pytest.approx(0.5 * field_range(strong, nice=False)[1], rel=1e-9)
    steps = np.array(highs[1:]) / np.array(highs[:-1])
    assert steps.min() >= 0.5 ** (1 / HALF_LIFE_FRAMES) - 1e-12  # no jump down
    assert highs[-1] == pytest.approx(field_range(weak, nice=False)[1])  # settled on the weak field
    assert movie.choose(strong)[1] == pytest.approx(field_range(strong, nice=False)[1])  # a new peak at once


# ------------------------------------------------------------------------------ the command line


@pytest.mark.quick
def test_negative_ranges_are_read_as_typed():
    """`--range -0.5,0.5` (no '='): argparse would take '-0.5,0.5' for an option."""
    from taichi_sph.cli import _parser
    from taichi_sph.render.commands import frame_options

    parser = _parser()
    for argv in (["render", "run.h5", "--range", "-0.5,0.5"],
                 ["run", str(PLATE2D), "--movie", "m.mp4", "--range", "-0.5,0.5"],
                 ["view", str(PLATE2D), "--range", "-0.5,0.5"]):
        assert frame_options(parser.parse_args(argv)).pressure_range == pytest.approx((-5e4, 5e4)), argv
    args = parser.parse_args(["render", "run.h5", "--range", "-1e-1,-2E-2", "--region", "-1,2,-0.5,1"])
    assert frame_options(args).pressure_range == pytest.approx((-1e4, -2e3))
    assert frame_options(args).region == pytest.approx((-1, 2, -0.5, 1))


def test_render_with_a_negative_range_gets_past_the_parser(tmp_path):
    missing = tmp_path / "missing.h5"
    done = subprocess.run([sys.executable, "-m", "taichi_sph", "render", str(missing), "--range", "-0.5,0.5"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 2 and "expected one argument" not in done.stderr
    assert "missing.h5: no such file" in done.stderr, done.stderr


# ------------------------------------------------------------------------------ the still


@pytest.fixture(scope="module")
def impact_state():
    """(scene, state dict, time, step) of the deep-tank impact at T_STILL, simulated on cpu."""
    from taichi_sph.sph.solver import Simulation

    scene = scene_mod.load(PLATE2D, DEEP)
    backend.init("cpu")
    sim = Simulation(scene)
    while sim.time < T_STILL:
        if sim.probe_rows == sim.probes.chunk:
            sim.take_probe_rows()  # nothing records them; keep the buffer from filling
        sim.step()
    return scene, sim.state(), sim.time, sim.step_count


def simulation_at(impact_state, arch):
    from taichi_sph.sph.solver import Simulation

    scene, state, t, step = impact_state
    backend.init(arch)
    sim = Simulation(scene)
    sim.set_state(state["position"], state["velocity"], state["density"], state["tag"], time=t, step=step)
    return sim


def front(image, renderer, scene) -> tuple[float, float]:
    """(depth of the front below the still surface in m, the pulse's share of the colour scale)
    down the column under the plate centre. The water ahead of the front (0.1-0.3 m above the
    floor) is at rest; the front is the deepest point whose colour is halfway from that water's
    colour to the column's highest."""
    x = scene.plate_centre[0]
    heights = np.arange(0.02, DEPTH - 0.1, 0.005)
    pixels = np.array([image[renderer.layout.image_index(x, z)] for z in heights])
    t, distance = renderer.colormap.decode(pixels)
    assert distance.max() < 3, "every pixel down the column is a colormap colour (water)"
    ahead = float(np.median(t[(heights > 0.1) & (heights < 0.3)]))
    peak = float(t.max())
    deepest = heights[np.nonzero(t >= (ahead + peak) / 2)[0][0]]
    return DEPTH - deepest, peak - ahead


@pytest.mark.parametrize("arch", ["cpu", "vulkan"])
def test_still_shows_the_front_where_the_sound_speed_puts_it(impact_state, arch):
    from taichi_sph.render import FrameOptions, Renderer
    from taichi_sph.render.options import impact_pressure
    from taichi_sph.render.ranges import NICE_STEPS

    if not backend.available(arch):
        pytest.skip(f"backend {arch} is not available here")
    scene = impact_state[0]
    sim = simulation_at(impact_state, arch)
    expected = scene.c0 * sim.time
    with Renderer(sim, FrameOptions(size=SIZE)) as r:
        image = r.render()
        depth, contrast = front(image, r, scene)
        low, high = r.drawn_range
        assert contrast >= VISIBLE, f"the pulse spans {contrast:.2f} of the colour scale"
        assert abs(depth - expected) <= FRONT_TOLERANCE, (depth, expected)
        # the field holds tension (the cavitation floor behind the pulse): symmetric, a round number
        assert low == -high and any(np.isclose(high / 10 ** np.floor(np.log10(high)), NICE_STEPS))
        assert 1e5 < high < 5e5  # the pulse is 2 bar by now, a seventh of the impact pressure

        # the colour bar states the range the frame was coloured with: its labels are exactly
        # those that label_colour_bar writes for drawn_range
        from taichi_sph.render import colours
        from taichi_sph.render.text import label_colour_bar

        lay = r.layout
        written = np.full_like(image, 255)
        label_colour_bar(written, lay.bar, lay.font_px, low, high, "p (bar)", 1e-5, colours.TEXT)
        labels = np.s_[:, lay.bar.x1 + 1:]
        assert np.array_equal(image[labels], written[labels])

    with Renderer(sim, FrameOptions(size=SIZE, pressure_range=(0.0, impact_pressure(scene)))) as old:
        old_image = old.render()
        old_depth, old_contrast = front(old_image, old, scene)
    # the old default's picture: the same field, too faint to see (the check above fails on it)
    assert old_contrast < VISIBLE / 2, f"the pulse spans {old_contrast:.2f} of the old fixed range"
    assert not np.array_equal(old_image[labels], image[labels])  # and its bar says so


def test_movie_frames_follow_smoothly_and_stills_get_their_own_range(impact_state, tmp_path):
    """A MovieHook colours its movie frame with the movie's smoothly varying range and the
    still of the same state with that frame's own round range; a user's --range wins."""
    from taichi_sph.render import movie_hook
    from taichi_sph.render.ranges import field_range

    sim = simulation_at(impact_state, "cpu")
    hook = movie_hook(sim, tmp_path / "m.mp4", size=SIZE, stills=[T_STILL])
    try:
        hook(sim)
        field = hook.renderer.plane.water_values()
        assert hook.movie_scale.range == pytest.approx(field_range(field, nice=False), rel=1e-6)
        assert hook.renderer.drawn_range == pytest.approx(field_range(field), rel=1e-6)  # the still, last
    finally:
        hook.close()
    assert hook.frames_written == 1 and len(hook.written_stills) == 1
    fixed = movie_hook(sim, tmp_path / "f.mp4", size=SIZE, pressure_range=(-5e4, 5e4))
    try:
        fixed(sim)
        assert fixed.renderer.drawn_range == (-5e4, 5e4)
    finally:
        fixed.close()
