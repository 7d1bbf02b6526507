"""Rendering with Taichi's GGUI: pressure-contour and particle frames, movies and stills,
and a live window. GGUI renders offscreen (no display needed) through any Vulkan driver,
Mesa's software lavapipe included; without one, NoVulkanError says what to install.

Modules:
    options   FrameOptions, scene-dependent defaults (pressure range, view region), parsers
    colours   the viridis lookup table as a Taichi field; background, wall, plate colours
    layout    plot area, colour bar, text bands; world <-> pixel maps
    text      labels drawn into captured frames (matplotlib's FreeType)
    window    GGUI windows with the Vulkan check; capture to uint8 (H, W, 3), top row first
    plane     the 2D tank / 3D slice: interpolated pressure contours, particle dots, the plate
    camera    3D particles from above or from the side
    frames    Renderer: one simulation's frames, annotated with time and colour range
    movie     MovieHook (render while simulating), render_file (re-render a run file)
    live      view: the live window (keys: space, s, r, c, escape)
    commands  the render and view commands and the run --movie options for taichi_sph.cli

Call taichi_sph.backend.init() before making a Renderer; importing this package does not.
"""

from .errors import NoDisplayError, NoVulkanError, RenderError
from .frames import Renderer
from .movie import MovieHook, MovieWriter, movie_hook, render_file
from .options import FrameOptions, default_pressure_range, default_region

__all__ = ["FrameOptions", "MovieHook", "MovieWriter", "NoDisplayError", "NoVulkanError", "RenderError",
           "Renderer", "default_pressure_range", "default_region", "movie_hook", "render_file", "view"]


def view(*args, **kwargs):
    """The live window (taichi_sph.render.live.view)."""
    from .live import view as live_view

    return live_view(*args, **kwargs)
