"""Text drawn into captured frames (numpy uint8 images), with the FreeType renderer that
matplotlib ships (matplotlib.ft2font, the engine under its Agg backend).

GGUI's own text (window.GUI) needs a real window; offscreen frames get their labels here,
after capture: one FreeType call per string, well under a millisecond.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

ASCENT = 0.76  # DejaVu Sans cap height over the pixel size: places the baseline


@lru_cache(maxsize=8)
def _font(size_px: int):
    from matplotlib import font_manager, ft2font

    path = font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans"))
    font = ft2font.FT2Font(path)
    font.set_size(size_px, 72)  # points at 72 dpi are pixels
    return font


def text_mask(text: str, size_px: int) -> tuple[np.ndarray, int]:
    """Coverage (0..1) of `text` at `size_px`, and the row of its baseline in that mask."""
    font = _font(int(size_px))
    font.set_text(text, 0.0)
    font.draw_glyphs_to_bitmap(antialiased=True)
    mask = np.asarray(font.get_image(), dtype=np.float32) / 255.0
    baseline = mask.shape[0] - int(round(font.get_descent() / 64.0))
    return mask, baseline


def text_width(text: str, size_px: int) -> int:
    return text_mask(text, size_px)[0].shape[1]


def draw_text(image: np.ndarray, text: str, x: float, y: float, size_px: int, colour=(0, 0, 0),
              align: str = "left", valign: str = "top") -> None:
    """Blend `text` into `image` (H, W, 3) uint8, top row first, in place.

    (x, y) is in pixels from the top-left corner; align is left | centre | right about x,
    valign top | middle | bottom about y (of the cap height, so labels line up with ticks)."""
    if not text:
        return
    mask, baseline = text_mask(text, size_px)
    h, w = mask.shape
    cap = ASCENT * size_px
    left = {"left": x, "centre": x - w / 2, "right": x - w}[align]
    base_y = {"top": y + cap, "middle": y + cap / 2, "bottom": y}[valign]
    top = int(round(base_y)) - baseline
    left = int(round(left))
    # clip the mask to the image
    r0, c0 = max(0, -top), max(0, -left)
    r1, c1 = min(h, image.shape[0] - top), min(w, image.shape[1] - left)
    if r0 >= r1 or c0 >= c1:
        return
    alpha = mask[r0:r1, c0:c1, None]
    region = image[top + r0:top + r1, left + c0:left + c1].astype(np.float32)
    ink = np.asarray(colour, dtype=np.float32)  # bytes
    image[top + r0:top + r1, left + c0:left + c1] = (region * (1 - alpha) + ink * alpha + 0.5).astype(np.uint8)


def label_colour_bar(image: np.ndarray, bar, font_px: int, low: float, high: float, unit: str,
                     scale: float = 1.0, colour=(0, 0, 0)) -> None:
    """Write the low, middle and high values (times `scale`) beside a colour bar, and its unit
    above it. `bar` is the bar's pixel Rect, rows counted from the bottom (layout.Rect)."""
    h, w = image.shape[:2]
    x = bar.x1 + 0.4 * font_px
    for value, row in ((low, bar.y0), ((low + high) / 2, (bar.y0 + bar.y1) / 2), (high, bar.y1)):
        draw_text(image, f"{value * scale:.3g}", x, h - row, font_px, colour, valign="middle")
    draw_text(image, unit, w - 0.4 * font_px, h - bar.y1 - 0.9 * font_px, font_px, colour, align="right",
              valign="bottom")
