"""Frame options (size, mode, colour ranges, view region, camera) and the parsers that turn
command-line text into them, with one-line errors that name the option and the value.

Defaults depend on the scene. The pressure range of a plate scene is read from each frame's
own field (render/ranges.py: a still gets its own round range, a movie a smoothly varying
one), because the field spans three decades over an impact, and so is a dam break's (its wall
impact is tens of times rho0 g H); a still tank keeps the fixed range 0 .. rho0 g H, its
hydrostatic field at every time. The view region of a plate scene
is the whole water depth under the plate (plate centre +- 0.5 m across, widened to fill the
frame; the floor and the domain top in view), where the impact's pressure wave travels down
to the floor and back; a still tank shows the whole tank.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from taichi_sph.analysis import series
from taichi_sph.render.errors import usage_error

MODES = ("contour", "particles")
COLOURINGS = ("pressure", "speed", "height")
QUANTITY_CODE = {name: code for code, name in enumerate(COLOURINGS)}  # the renderers' kernels take the code
CAMERAS = ("above", "side", "plate")  # plate: from above, framed on the plate and its splash
MIN_SIZE, MAX_SIZE = 32, 8192
ROI_HALF_WIDTH = 0.5  # m either side of the plate centre (the layout widens it to fill the frame)
TANK_MARGIN = 0.03  # views show this fraction of the tank beyond its walls and floor


@dataclass(frozen=True)
class FrameOptions:
    """How frames look. None for a range or region means the scene's default."""
    size: tuple[int, int] = (1280, 720)
    mode: str = "contour"  # contour: interpolated pressure field; particles: dots
    colour_by: str = "pressure"  # particles only: pressure, speed or height (above the still surface)
    pressure_range: tuple[float, float] | None = None  # Pa; resolved None: each frame's own (ranges.py)
    speed_range: tuple[float, float] | None = None  # m/s
    height_range: tuple[float, float] | None = None  # m above the still surface
    region: tuple[float, float, float, float] | None = None  # x0, x1, z0, z1 (m) of the plane shown
    camera: str = "above"  # 3D particle views: above, side or plate (from above, framed on the plate)

    def resolved(self, scene) -> FrameOptions:
        """These options with every scene-dependent default filled in and checked."""
        opts = replace(self, size=even_size(self.size),
                       pressure_range=self.pressure_range or default_pressure_range(scene),
                       speed_range=self.speed_range or default_speed_range(scene),
                       height_range=self.height_range or default_height_range(scene),
                       region=self.region or default_region(scene))
        if opts.mode not in MODES:
            raise usage_error(f"--mode {opts.mode}: expected one of {', '.join(MODES)}")
        if opts.colour_by not in COLOURINGS:
            raise usage_error(f"--colour {opts.colour_by}: expected one of {', '.join(COLOURINGS)}")
        if opts.camera not in CAMERAS:
            raise usage_error(f"--camera {opts.camera}: expected one of {', '.join(CAMERAS)}")
        if opts.camera == "plate" and scene.plate is None:
            raise usage_error("--camera plate: the scene has no plate; expected above or side")
        return opts


# -- scene-dependent defaults -------------------------------------------------------------------

def plate_speed_max(scene) -> float:
    """The largest downward plate speed the scene prescribes (m/s); 0 without a plate."""
    return scene.largest_plate_speed


def default_pressure_range(scene) -> tuple[float, float] | None:
    """None for a plate scene or a dam break (dry floor): each frame's pressure field sets its
    own range (ranges.py), as an impact's pressures are far above the hydrostatic ones. A still
    tank: (0, rho0 g H) in Pa, the hydrostatic floor pressure, or 1 bar without gravity."""
    if plate_speed_max(scene) > 0 or scene.has_dry_floor:
        return None
    top = scene.fluid.rho0 * scene.fluid.gravity * scene.tank.water_depth
    return 0.0, top if top > 0 else 1e5


def impact_pressure(scene) -> float:
    """rho0 c0 V (1 + 2V/c0) in Pa: the piston pressure behind the impact's front to first order
    in V/c0 (docs/physics.md), the scale of the pressures at the plate in the first instants of
    an impact; 0 without a moving plate."""
    v = plate_speed_max(scene)
    return series.acoustic_theory(scene.fluid.rho0, scene.c0, v) if v > 0 else 0.0


def default_speed_range(scene) -> tuple[float, float]:
    """(0, u_max) in m/s: twice the plate speed (the edge jets outrun the plate), the shallow-
    water wave speed sqrt(g H) in a still tank, or twice it on a dry floor: Ritter's dam-break
    front, 2 sqrt(g H), the fastest the released water runs."""
    v = plate_speed_max(scene)
    wave = math.sqrt(scene.fluid.gravity * scene.tank.water_depth)
    top = 2.0 * v if v > 0 else (2.0 * wave if scene.has_dry_floor else wave)
    return 0.0, top if top > 0 else 1.0


def default_height_range(scene) -> tuple[float, float]:
    """(0, top) in m above the still surface: a fifth of the plate's width (0.05 m for the seed's
    plate; its splash rises a few centimetres in 30 ms), or the water depth without a plate.
    Water below the surface takes the lowest colour, so the lifted water stands out."""
    top = 0.2 * scene.plate.width if scene.plate is not None else scene.tank.water_depth
    return 0.0, top


def default_region(scene) -> tuple[float, float, float, float]:
    """(x0, x1, z0, z1): for plate scenes the water column under the plate from a little below
    the floor to the domain top, else the whole tank with a little of its walls and floor."""
    length, top = scene.tank.length, scene.tank.height
    if scene.plate is None:
        m = TANK_MARGIN * max(length, top)
        return -m, length + m, -m, top
    m = TANK_MARGIN * top
    cx = scene.plate_centre[0]
    x0, x1 = max(0.0, cx - ROI_HALF_WIDTH), min(length, cx + ROI_HALF_WIDTH)
    return x0, x1, -m, top


def even_size(size) -> tuple[int, int]:
    """Width and height rounded up to even numbers (libx264's yuv420p needs both even)."""
    w, h = (int(v) for v in size)
    return w + w % 2, h + h % 2


# -- parsers (command-line text -> values) ------------------------------------------------------

def _numbers(option: str, text: str, count: int | None, what: str) -> list[float]:
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise usage_error(f"{option} {text}: expected {what}") from None
    if (count is not None and len(values) != count) or not all(math.isfinite(v) for v in values):
        raise usage_error(f"{option} {text}: expected {what}")
    return values


def parse_size(text: str, option: str = "--size") -> tuple[int, int]:
    """'1280x720' -> (1280, 720); odd sizes are rounded up to even."""
    parts = str(text).lower().split("x")
    expected = f"WIDTHxHEIGHT in pixels, e.g. 1280x720, each {MIN_SIZE}..{MAX_SIZE}"
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise usage_error(f"{option} {text}: expected {expected}")
    w, h = (int(p) for p in parts)
    if not (MIN_SIZE <= w <= MAX_SIZE and MIN_SIZE <= h <= MAX_SIZE):
        raise usage_error(f"{option} {text}: expected {expected}")
    return even_size((w, h))


def parse_range_bar(text: str, option: str = "--range") -> tuple[float, float]:
    """'PMIN,PMAX' in bar -> (PMIN, PMAX) in Pa."""
    lo, hi = _numbers(option, text, 2, "PMIN,PMAX in bar with PMIN < PMAX, e.g. 0,20")
    if not lo < hi:
        raise usage_error(f"{option} {text}: expected PMIN,PMAX in bar with PMIN < PMAX, e.g. 0,20")
    return lo * 1e5, hi * 1e5


def parse_height_range(text: str, option: str = "--height-range") -> tuple[float, float]:
    """'ZMIN,ZMAX' in m above the still surface."""
    what = "ZMIN,ZMAX in m above the still surface with ZMIN < ZMAX, e.g. 0,0.1"
    lo, hi = _numbers(option, text, 2, what)
    if not lo < hi:
        raise usage_error(f"{option} {text}: expected {what}")
    return lo, hi


def parse_speed_range(text: str, option: str = "--speed-range") -> tuple[float, float]:
    """'UMIN,UMAX' in m/s."""
    lo, hi = _numbers(option, text, 2, "UMIN,UMAX in m/s with UMIN < UMAX, e.g. 0,8")
    if not lo < hi:
        raise usage_error(f"{option} {text}: expected UMIN,UMAX in m/s with UMIN < UMAX, e.g. 0,8")
    return lo, hi


def parse_times(text: str, option: str = "--stills") -> tuple[float, ...]:
    """'0.01,0.019' -> (0.01, 0.019): simulated times in seconds, sorted, each >= 0."""
    values = _numbers(option, text, None, "simulated times in seconds separated by commas, e.g. 0.01,0.019")
    if any(v < 0 for v in values):
        raise usage_error(f"{option} {text}: expected times >= 0 s")
    return tuple(sorted(set(values)))


def parse_region(text: str, option: str = "--region") -> tuple[float, float, float, float]:
    """'X0,X1,Z0,Z1' in metres (the horizontal and the vertical extent of the plane shown)."""
    what = "X0,X1,Z0,Z1 in m with X0 < X1 and Z0 < Z1, e.g. 2.5,3.5,0.5,1.3"
    x0, x1, z0, z1 = _numbers(option, text, 4, what)
    if not (x0 < x1 and z0 < z1):
        raise usage_error(f"{option} {text}: expected {what}")
    return x0, x1, z0, z1


def parse_fps(text, option: str = "--fps") -> float:
    try:
        fps = float(text)
    except (TypeError, ValueError):
        raise usage_error(f"{option} {text}: expected frames per second, a number in (0, 240]") from None
    if not (0 < fps <= 240):
        raise usage_error(f"{option} {text}: expected frames per second, a number in (0, 240]")
    return fps


def parse_positive(text, option: str, what: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise usage_error(f"{option} {text}: expected {what}, a number > 0") from None
    if not (value > 0 and math.isfinite(value)):
        raise usage_error(f"{option} {text}: expected {what}, a number > 0")
    return value
