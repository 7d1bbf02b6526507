"""`Renderer`: frames of one Simulation, as uint8 images with the time and the colour bar's
range written on them.

    2D scene, mode contour    interpolated pressure in the view region, plate on top
    2D scene, mode particles  dots coloured by pressure or speed
    3D scene, mode contour    the pressure slice through the plate's centre plane (y = const)
    3D scene, mode particles  shaded particles from above or from the side (`camera`)

Colour ranges (ranges.py): a speed range and a range the user gave are fixed; otherwise a
still tank's is 0 .. rho0 g H and a plate scene's pressure range is read from each frame's own
field (`render()` alone: the still's own round range; `render(scale=renderer.pressure_scale(
movie=True))`: a range that follows the field smoothly from frame to frame). The range a
frame was coloured with is written on its colour bar and kept in `drawn_range`.

A Renderer owns one GGUI window (offscreen unless the caller passes a live one) and draws
every frame into it: fields and the window are made once, so rendering thousands of frames
does not grow memory. Use it as a context manager, or call close().
"""

from __future__ import annotations

import numpy as np

from taichi_sph.render import colours
from taichi_sph.render.camera import CameraRenderer
from taichi_sph.render.colours import Colormap
from taichi_sph.render.layout import Layout
from taichi_sph.render.options import FrameOptions
from taichi_sph.render.plane import PlaneRenderer
from taichi_sph.render.ranges import FixedRange, FrameRange, MovieRange
from taichi_sph.render.text import draw_text, label_colour_bar
from taichi_sph.render.window import capture, open_window


def slice_position(scene) -> float:
    """y of the 3D pressure slice: the plate's centre plane, else the tank's middle."""
    return scene.plate_centre[1] if scene.plate is not None else scene.tank.width / 2


class Renderer:
    def __init__(self, sim, options: FrameOptions | None = None, window=None, title: str = "taichi-sph"):
        self.sim = sim
        self.scene = sim.scene
        self.options = (options or FrameOptions()).resolved(sim.scene)
        self.size = self.options.size
        self.layout = Layout.fit(self.size, self.options.region)
        self.owns_window = window is None
        self.window = window if window is not None else open_window(title, self.size, show=False)
        self.canvas = self.window.get_canvas()
        self.colormap = Colormap()
        three_d = self.scene.dim == 3
        self.plane = PlaneRenderer(sim, self.layout, self.colormap,
                                   slice_y=slice_position(self.scene) if three_d else None)
        self.camera = CameraRenderer(sim, self.layout, self.colormap) if three_d else None
        self.scene3d = self.window.get_scene() if three_d else None
        self.still_scale = self.pressure_scale()
        self.drawn_range: tuple[float, float] | None = None  # the last frame's colour range

    # -- what a frame shows -----------------------------------------------------------------------
    def colour_quantity(self, mode: str, colour_by: str) -> str:
        """pressure, speed or height: contours are always pressure."""
        return "pressure" if mode == "contour" else colour_by

    def pressure_scale(self, movie: bool = False):
        """A new chooser of pressure colour ranges (ranges.py): the options' fixed range if they
        have one, else each frame's own (movie: followed smoothly; one chooser per movie)."""
        if self.options.pressure_range is not None:
            return FixedRange(self.options.pressure_range)
        return MovieRange() if movie else FrameRange()

    def scale_for(self, quantity: str, scale=None):
        """The range chooser for this quantity: speed's is fixed; pressure's is `scale` if given."""
        if quantity == "speed":
            return FixedRange(self.options.speed_range)
        if quantity == "height":
            return FixedRange(self.options.height_range)
        return scale if scale is not None else self.still_scale

    def title(self, mode: str, camera: str) -> str:
        t = f"t = {self.sim.time:.5f} s"
        if self.scene.dim == 3:
            view = (f"slice y = {slice_position(self.scene):.3g} m" if mode == "contour"
                    else {"above": "from above", "side": "from the side", "plate": "the plate from above"}[camera])
            t += f"   {view}"
        return t

    # -- drawing ----------------------------------------------------------------------------------
    def draw(self, mode: str | None = None, colour_by: str | None = None, camera: str | None = None,
             scale=None) -> tuple[float, float]:
        """Issue the GGUI calls for the simulation's current state (nothing is captured);
        returns the colour range used (also kept in drawn_range). `scale`: a pressure range
        chooser (pressure_scale()); default: the still's own range, or the fixed one."""
        mode = mode or self.options.mode
        colour_by = colour_by or self.options.colour_by
        camera = camera or self.options.camera
        quantity = self.colour_quantity(mode, colour_by)
        chooser = self.scale_for(quantity, scale)
        if self.camera is not None and mode == "particles":
            self.plane.backdrop(self.canvas)
            self.drawn_range = self.camera.draw(self.scene3d, self.canvas, camera, quantity, chooser)
        else:
            self.drawn_range = self.plane.draw(self.canvas, mode, quantity, chooser)
        return self.drawn_range

    def annotate(self, image: np.ndarray, mode: str | None = None, colour_by: str | None = None,
                 camera: str | None = None) -> np.ndarray:
        """Write the time and the colour bar's range (the last drawn frame's) and unit on a
        captured image, in place."""
        mode = mode or self.options.mode
        quantity = self.colour_quantity(mode, colour_by or self.options.colour_by)
        lay, font = self.layout, self.layout.font_px
        draw_text(image, self.title(mode, camera or self.options.camera), lay.plot.x0, 0.3 * font, font,
                  colours.TEXT)
        low, high = self.drawn_range
        unit, scale = {"pressure": ("p (bar)", 1e-5), "speed": ("|u| (m/s)", 1.0),
                       "height": ("z - z0 (m)", 1.0)}[quantity]
        label_colour_bar(image, lay.bar, font, low, high, unit, scale, colours.TEXT)
        return image

    def render(self, mode: str | None = None, colour_by: str | None = None, camera: str | None = None,
               scale=None) -> np.ndarray:
        """The current state as an annotated (height, width, 3) uint8 image, top row first
        (`scale` as in draw)."""
        self.draw(mode, colour_by, camera, scale)
        return self.annotate(capture(self.window), mode, colour_by, camera)

    # -- lifetime ---------------------------------------------------------------------------------
    def close(self) -> None:
        if self.owns_window and self.window is not None:
            self.window.destroy()
        self.window = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
