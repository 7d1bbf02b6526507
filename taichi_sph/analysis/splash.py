"""The splash of a plate impact, measured on a particle frame (docs/physics.md §18).

The still surface z0 (tank.water_depth above the water's base) and the plate's footprint (its centre and half sizes
along the horizontal axes) are the references. In a frame:

* the **lifted** water is every active fluid particle whose centre is above z0 (z > z0; the
  still water's top layer has its centres dx/2 below it): the sheet and spray a plate throws
  up, and the mound it raises;
* a lifted particle with no other fluid particle in the 3^d block of cells of side dx
  around its own is a **droplet**: it is counted, and left out of the two measures below,
  which would otherwise follow one stray particle;
* the **height** is how high it has risen: the largest z - z0 (and its 99th percentile, less
  bound to one particle);
* the **front** is how far the raised water has travelled outward from the plate's edge: the
  largest distance beyond the footprint, max over the horizontal axes of |x_k - c_k| - a_k
  (a square's edges in 3D, the edge in 2D; negative over the plate), over the lifted water
  that has risen at least half the height: the outer half-height edge of the splash, a
  length that does not hang on how the last, thinnest layer is resolved;
* the **reach** is the same distance over all the lifted water: the leading edge of the
  raised surface, however little it has risen.

With no lifted water all are 0. A sheet thinner than a few dx is not resolved, so the
height of a thin jet converges slowly with dx.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import numpy as np

PERCENTILE = 99.0


@dataclass(frozen=True)
class Splash:
    time: float  # s, the frame's time (from contact when the plate starts on the surface)
    height_m: float  # the largest rise above the still surface
    height_p99_m: float
    front_m: float  # the outward distance beyond the plate's edge of the water risen >= height / 2
    reach_m: float  # the outward distance beyond the plate's edge of any lifted water
    lifted: int  # lifted particles, droplets included
    droplets: int

    def as_dict(self) -> dict:
        return asdict(self)


def isolated(points: np.ndarray, others: np.ndarray, cell: float) -> np.ndarray:
    """For each of `points` (n, d): True when no point of `others` (m, d) other than itself lies in
    the 3^d block of cells of side `cell` around its own (`points` are among `others`)."""
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    d = points.shape[1]
    origin = np.minimum(points.min(axis=0), others.min(axis=0)) - cell
    cells_o = np.floor((others - origin) / cell).astype(np.int64)
    cells_p = np.floor((points - origin) / cell).astype(np.int64)
    dims = tuple(int(v) + 3 for v in np.maximum(cells_o.max(axis=0), cells_p.max(axis=0)))
    sorted_keys = np.sort(np.ravel_multi_index(cells_o.T, dims))
    count = np.zeros(len(points), dtype=np.int64)
    for offset in itertools.product((-1, 0, 1), repeat=d):
        k = np.ravel_multi_index((cells_p + np.array(offset)).T, dims)
        count += np.searchsorted(sorted_keys, k, side="right") - np.searchsorted(sorted_keys, k, side="left")
    return count <= 1  # the point itself


def measure(position: np.ndarray, active: np.ndarray, *, surface: float, centre, half_size, dx: float,
            time: float = 0.0) -> Splash:
    """The splash in one frame: `position` (n, d) of the fluid particles, `active` (n,) the ones
    still in the domain, `surface` the still-water level z0, `centre` and `half_size` the plate's
    footprint along the d - 1 horizontal axes, `dx` the particle spacing (module docstring)."""
    x = np.asarray(position, dtype=float)[np.asarray(active, dtype=bool)]
    d = x.shape[1]
    centre, half_size = np.asarray(centre, dtype=float)[:d - 1], np.asarray(half_size, dtype=float)[:d - 1]
    rise = x[:, -1] - surface
    lifted = x[rise > 0]
    if len(lifted) == 0:
        return Splash(time=float(time), height_m=0.0, height_p99_m=0.0, front_m=0.0, reach_m=0.0, lifted=0,
                      droplets=0)
    near = x[rise > -2 * dx]  # the neighbours a lifted particle can have
    drop = isolated(lifted, near, dx)
    sheet = lifted[~drop] if np.any(~drop) else lifted
    outward = np.max(np.abs(sheet[:, :-1] - centre) - half_size, axis=1)
    height = sheet[:, -1] - surface
    top = float(height.max())
    return Splash(time=float(time), height_m=top, height_p99_m=float(np.percentile(height, PERCENTILE)),
                  front_m=float(outward[height >= 0.5 * top].max()), reach_m=float(outward.max()),
                  lifted=int(len(lifted)), droplets=int(drop.sum()))


def plate_footprint(scene_values: dict) -> tuple[np.ndarray, np.ndarray]:
    """The plate's centre and half sizes along the horizontal axes from a run file's scene values
    (RunFile.scene_values); the centre defaults to the tank's, as the scene's does."""
    dim = int(scene_values["scene.dim"])
    extents = [float(scene_values["tank.length"])]
    sizes = [float(scene_values["plate.width"])]
    if dim == 3:
        extents.append(float(scene_values["tank.width"]))
        sizes.append(float(scene_values["plate.depth"]))
    centre = scene_values.get("plate.centre")
    centre = np.asarray(centre, dtype=float) if centre is not None and len(np.atleast_1d(centre)) \
        else np.asarray(extents) / 2
    return centre, np.asarray(sizes) / 2


def still_surface(run_file) -> float:
    """The still surface z0 of a run file (files written before it was recorded: tank.water_depth)."""
    return float(run_file.attrs.get("water_surface", run_file.scene_values["tank.water_depth"]))


def splash_report(run_file, times) -> list[dict] | None:
    """The splash (measure) in the frame nearest each of `times` (s) of a plate run with a free
    surface, one dict each with the time asked for; None for a run without a plate or frames."""
    sv = run_file.scene_values
    if "plate.width" not in sv or not run_file.frame_keys:
        return None
    centre, half = plate_footprint(sv)
    frame_times = run_file.frame_times()
    rows = []
    for t in times:
        k = int(np.argmin(np.abs(frame_times - t)))
        frame = run_file.frame(k)
        s = measure(frame["position"], frame["active"], surface=still_surface(run_file), centre=centre,
                    half_size=half, dx=float(sv["resolution.dx"]), time=float(frame_times[k]))
        rows.append(dict(s.as_dict(), asked_time=float(t)))
    return rows
