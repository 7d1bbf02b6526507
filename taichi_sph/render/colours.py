"""Colours: the perceptual colormap (a lookup table built once from matplotlib's viridis and
uploaded as Taichi fields), and the fixed colours of background, walls, plate and text.

Every colour is defined as bytes, because GGUI reaches bytes by two roads: an image field's
float c becomes floor(255 c) (taichi/ui/staging_buffer.py), while a colour given to a draw
call (triangles, circles) is rounded by the rasteriser. `for_image` and `for_shader` give the
float that lands on the intended byte on each road, so a frame's pixels are exactly the
bytes below, and tests compare them exactly.
"""

from __future__ import annotations

import numpy as np
import taichi as ti

COLORMAP = "viridis"
LUT_SIZE = 256
BACKGROUND = (255, 255, 255)  # no water: white, as in a printed figure
WALL = (158, 158, 158)  # tank floor and walls outside the water
PLATE = (217, 26, 26)  # red: far from every viridis colour and from white and grey
TEXT = (0, 0, 0)
TANK_EDGES = (115, 115, 115)  # 3D tank outline


def for_image(rgb) -> tuple[float, float, float]:
    """Bytes -> the float that an image field needs to show them (GGUI floors 255 c)."""
    return tuple((int(v) + 0.5) / 255.0 for v in rgb)


def for_shader(rgb) -> tuple[float, float, float]:
    """Bytes -> the float that a draw call needs to show them (the rasteriser rounds)."""
    return tuple(int(v) / 255.0 for v in rgb)


def lut(name: str = COLORMAP, size: int = LUT_SIZE) -> np.ndarray:
    """(size, 3) uint8 RGB samples of a matplotlib colormap, from its low end to its high end."""
    from matplotlib import colormaps

    return np.round(colormaps[name](np.linspace(0.0, 1.0, size))[:, :3] * 255).astype(np.uint8)


@ti.data_oriented
class Colormap:
    """A colormap as Taichi fields: `colour(t)` for image fields and `shader_colour(t)` for
    draw calls map t in [0, 1] (clamped) to the same bytes."""

    def __init__(self, name: str = COLORMAP, size: int = LUT_SIZE):
        self.table = lut(name, size)
        self.size = size
        self.image_field = ti.Vector.field(3, ti.f32, size)
        self.image_field.from_numpy(((self.table.astype(np.float32) + 0.5) / 255).astype(np.float32))
        self.shader_field = ti.Vector.field(3, ti.f32, size)
        self.shader_field.from_numpy((self.table.astype(np.float32) / 255).astype(np.float32))

    @ti.func
    def index(self, t):
        return ti.cast(ti.min(ti.max(t, 0.0), 1.0) * (self.size - 1) + 0.5, ti.i32)

    @ti.func
    def colour(self, t):
        return self.image_field[self.index(t)]

    @ti.func
    def shader_colour(self, t):
        return self.shader_field[self.index(t)]

    def decode(self, rgb_bytes) -> tuple[np.ndarray, np.ndarray]:
        return decode(rgb_bytes, self.table)


def decode(rgb_bytes, table: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of the colormap for uint8 pixels (..., 3): (t in [0, 1] of the nearest table
    colour, its distance in byte units). Tests read values back from frames with it."""
    ref = (lut() if table is None else table).astype(float)
    px = np.asarray(rgb_bytes, dtype=float)[..., None, :]
    d2 = ((px - ref) ** 2).sum(axis=-1)
    nearest = np.argmin(d2, axis=-1)
    distance = np.sqrt(np.take_along_axis(d2, nearest[..., None], -1)[..., 0])
    return nearest / (len(ref) - 1), distance
