"""The scene's physical checks: what a Scene must satisfy beyond each key's own type and range
(config/keys.py): the water inside the tank, the resolution against the water and the plate,
the sound speed, the plate's travel, the scheme's combinations, the probes, the air region and
the bubbly mixture. `check_geometry` runs them in order once a Scene is built (config/scene.py:
from_dict); each raises SceneError naming the key, the value and what was expected. The checks
read the Scene (config/scene_model.py), never the loader that calls them.
"""

from __future__ import annotations

import math

import numpy as np

from taichi_sph.config.keys import Probe
from taichi_sph.config.scene_model import SYMMETRY_AXIS_NAMES, UNBOUNDED, Scene
from taichi_sph.errors import SceneError

# Particle slots are indexed by Taichi i32 fields (sph/particles.py), so no scene may hold more.
MAX_PARTICLES = 2 ** 31 - 1


# The keys of the sizes along x and y, for messages about a relation between them.
PLATE_SIZE_KEYS = ("plate.width", "plate.depth")
TANK_SIZE_KEYS = ("tank.length", "tank.width")
WATER_SIZE_KEYS = ("tank.water_length", "tank.water_width")
# A water extent within this of the tank's is the tank's (TOML decimals against a sum of them).
WATER_EXTENT_SLACK = 1e-12


def _check_water_extent(s: Scene) -> None:
    """tank.water_length (and water_width): only the horizontal axes a scene has, and inside the
    tank. How thin the water may be is the resolution check's (two kernel supports across)."""
    if s.dim == 2 and s.tank.water_width is not None:
        raise SceneError(f"tank.water_width = {s.tank.water_width!r}: only 3D scenes have a width; remove it "
                         f"or set scene.dim = 3")
    for key_name, tank_key, size, extent in zip(WATER_SIZE_KEYS, TANK_SIZE_KEYS, s.water_extent, s.tank_extent):
        if size > extent + WATER_EXTENT_SLACK:
            raise SceneError(f"{key_name} = {size!r}: the water would reach past the tank's wall; expected at "
                             f"most {tank_key} = {extent!r} (the water fills from the wall at 0)")


def _check_water_under_plate(s: Scene) -> None:
    """With a plate, the water's free edge (tank.water_length, water_width) must be clear of the
    plate: at least one kernel support (2 h) beyond the plate's far edge, so that the plate
    meets still water across its whole face and its edge jets start over water, not at the
    water's edge."""
    for axis, (size, extent) in enumerate(zip(s.water_extent, s.tank_extent)):
        far_edge = s.plate_centre[axis] + s.plate_half_size[axis]
        if size >= extent - WATER_EXTENT_SLACK or size >= far_edge + 2 * s.h:
            continue
        name = "xy"[axis]
        raise SceneError(f"{WATER_SIZE_KEYS[axis]} = {size!r}: the water's edge would be under or beside the "
                         f"plate, which spans {name} up to {far_edge:g} m; expected at least {far_edge + 2 * s.h:g} "
                         f"m (the plate's edge plus a kernel support, 2 h = {2 * s.h:g} m), or no [plate] for "
                         f"a dam break on a dry floor")


BUBBLY_MAX_AERATION = 0.2  # void fractions beyond are no dilute bubbly mixture


def _check_bubbly(s: Scene) -> None:
    """fluid.mixture = 'bubbly': a dilute void fraction, the liquid's sound speed a number, one atmosphere."""
    f = s.fluid
    if not 0 <= f.aeration < BUBBLY_MAX_AERATION:
        raise SceneError(f"fluid.aeration = {f.aeration!r}: expected 0 <= aeration < {BUBBLY_MAX_AERATION:g} for "
                         "fluid.mixture = 'bubbly' (a dilute bubbly mixture; 0.0078 is 0.78 %)")
    if isinstance(f.c0, str):
        raise SceneError(f"fluid.c0 = {f.c0!r}: fluid.mixture = 'bubbly' takes the liquid's own sound speed "
                         "(water: 1480 m/s); the mixture's follows from the bubbles")
    if s.air is not None and s.air.pressure != f.atmosphere:
        raise SceneError(f"air.pressure = {s.air.pressure!r}: the air's atmosphere must be the bubbles' one, "
                         f"fluid.atmosphere = {f.atmosphere!r}")
    if f.min_pressure is not None and f.min_pressure <= -f.atmosphere:
        raise SceneError(f"fluid.min_pressure = {f.min_pressure!r}: a bubbly mixture's gauge pressure cannot "
                         f"reach the vacuum, -fluid.atmosphere = {-f.atmosphere:g} Pa")


def _check_air(s: Scene) -> None:
    """An air region (air.model = 'particles'): thick enough for the resolution, inside the
    domain, and around the plate when there is one (the cushion forms under it)."""
    a = s.air
    if a.layer < 4 * s.h:
        raise SceneError(f"air.layer = {a.layer!r}: the air region must span at least two kernel supports (4 h = "
                         f"{4 * s.h:g} m at resolution.dx = {s.resolution.dx!r}); expected air.layer >= {4 * s.h:g}")
    if a.width is not None and a.width < 4 * s.h:
        raise SceneError(f"air.width = {a.width!r}: expected at least two kernel supports, 4 h = {4 * s.h:g} m")
    lo, hi = s.air_box()
    if a.side == "above" and hi[-1] > s.tank.height:
        raise SceneError(f"air.layer = {a.layer!r}: the air would reach {hi[-1]:g} m (the still surface at "
                         f"{s.water_surface:g} m plus the layer), above tank.height = {s.tank.height!r}")
    if s.fluid.min_pressure is not None and s.fluid.min_pressure < -a.pressure:
        raise SceneError(f"fluid.min_pressure = {s.fluid.min_pressure!r}: with air the water's gauge pressure "
                         f"cannot fall below the vacuum, -air.pressure = {-a.pressure:g} Pa")
    if s.plate is None:
        return
    if a.side == "below":
        raise SceneError("air.side = 'below' does not combine with [plate]: an air layer under the water is the "
                         "gas piston's; a plate meets the air above the surface (air.side = 'above')")
    plate_lo = np.append(np.array(s.plate_centre) - np.array(s.plate_half_size[:-1]), s.plate_bottom0)
    plate_hi = np.append(np.array(s.plate_centre) + np.array(s.plate_half_size[:-1]),
                         s.plate_bottom0 + s.plate.thickness)
    margin = 2 * s.h
    for axis in range(s.dim - 1):
        if plate_lo[axis] - margin < lo[axis] - 1e-12 and lo[axis] > 0 or \
                plate_hi[axis] + margin > hi[axis] + 1e-12 and hi[axis] < s.tank_extent[axis]:
            raise SceneError(f"air.width = {a.width!r}: the air region spans {'xy'[axis]} = [{lo[axis]:g}, "
                             f"{hi[axis]:g}] m and misses part of the plate ({plate_lo[axis]:g} to {plate_hi[axis]:g} "
                             f"m) and its kernel support (2 h = {margin:g} m); expected air.width >= "
                             f"{plate_hi[axis] - plate_lo[axis] + 2 * margin:g}")
    if s.plate.gap < 0 or plate_hi[-1] + margin > hi[-1]:
        raise SceneError(f"air.layer = {a.layer!r}: the air region ({lo[-1]:g} to {hi[-1]:g} m) misses the plate, "
                         f"which starts at {plate_lo[-1]:g} to {plate_hi[-1]:g} m (plate.gap = {s.plate.gap!r}); "
                         f"expected plate.gap >= 0 and air.layer >= plate.gap + plate.thickness + 2 h = "
                         f"{s.plate.gap + s.plate.thickness + margin:g}")


def _check_symmetry(s: Scene) -> None:
    """resolution.symmetry: horizontal axes the scene has, each named once, and a scene that is
    symmetric about the plane through the plate's centre across each: a plate on the tank's
    centre, water over the whole floor, an even number of lattice columns (none on the plane),
    no air phase. A probe needs no twin: on the dropped side it is read at its mirror point."""
    names = list(s.resolution.symmetry)
    given = f"resolution.symmetry = {names!r}"
    horizontal = SYMMETRY_AXIS_NAMES[:s.dim - 1]
    expected = " or ".join(repr(list(c)) for c in (("x",), ("y",), ("x", "y"))[:1 if s.dim == 2 else 3])
    for name in names:
        if name == "z" or (s.dim == 2 and name == "y"):
            what = ("the vertical axis" if name == "z"
                    else "not an axis of a 2D scene (its axes are x and the vertical z)")
            raise SceneError(f"{given}: {name!r} is {what}; a mirror plane is vertical, across a horizontal axis "
                             f"(gravity, the floor and the plate's motion are along the vertical); expected {expected}")
        if name not in horizontal:
            raise SceneError(f"{given}: unknown axis {name!r}; expected {expected}")
        if names.count(name) > 1:
            raise SceneError(f"{given}: the axis {name!r} is named twice; expected {expected}")
    if s.plate is None:
        raise SceneError(f"{given}: the scene has no [plate]; the mirror planes pass through the plate's centre "
                         "(a dam break or a still tank is computed whole: expected resolution.symmetry = [])")
    if s.air is not None:
        raise SceneError(f"{given} does not combine with [air] (air.model = {s.air.model!r}): the mirror images "
                         "are single-phase water; expected resolution.symmetry = [] or no [air]")
    for axis in s.symmetry_axes:
        name = SYMMETRY_AXIS_NAMES[axis]
        extent, centre = s.tank_extent[axis], s.plate_centre[axis]
        if abs(centre - extent / 2) > 1e-9 * extent:
            raise SceneError(f"plate.centre = {list(s.plate_centre)!r}: with {given} the plate must sit on the "
                             f"tank's centre along {name} ({TANK_SIZE_KEYS[axis]} / 2 = {extent / 2:g} m), so "
                             f"that the scene is symmetric about the plane {name} = {extent / 2:g} m")
        if s.water_extent[axis] < extent - WATER_EXTENT_SLACK:
            raise SceneError(f"{WATER_SIZE_KEYS[axis]} = {s.water_extent[axis]!r}: with {given} the water must "
                             f"fill the tank along {name} ({TANK_SIZE_KEYS[axis]} = {extent!r}), so that it is "
                             "symmetric about the plate's centre")
        count = s.lattice_counts[axis]
        if count % 2:
            raise SceneError(f"resolution.dx = {s.resolution.dx!r}: with {given} the lattice has {count} columns "
                             f"along {name} ({TANK_SIZE_KEYS[axis]} / dx rounded), an odd number, so one column "
                             f"would sit on the mirror plane; expected an even number, e.g. resolution.dx = "
                             f"{extent / (count + 1):g}")


def _check_levels(s: Scene) -> None:
    """resolution.levels and its boxes: a fine region of the scene's axes inside the tank (the
    plate's default where it has one), a coarsest spacing the water can hold, each level's box
    far enough inside the next coarser one that the coarser level's band draws on particles of
    the finer level alone (a gap of a band and a kernel support), and no air phase."""
    r = s.resolution
    given = f"resolution.levels = {r.levels!r}"
    if s.air is not None:
        raise SceneError(f"{given} does not combine with [air] (air.model = {s.air.model!r}): the air phase is "
                         "computed at one resolution; expected resolution.levels = 1 or no [air]")
    axes = ("x", "z") if s.dim == 2 else ("x", "y", "z")
    sizes = s.tank_extent + (s.tank.height,)
    if r.fine_region is not None:
        where = f"resolution.fine_region = {list(r.fine_region)!r}"
        shape = ", ".join(f"{a}_lo, {a}_hi" for a in axes)
        if len(r.fine_region) != 2 * s.dim:
            raise SceneError(f"{where}: expected {2 * s.dim} numbers, [{shape}] (m)")
        for a, (lo, hi, size) in enumerate(zip(r.fine_region[0::2], r.fine_region[1::2], sizes)):
            if not 0 <= lo < hi <= size:
                raise SceneError(f"{where}: the box along {axes[a]} ({lo:g} to {hi:g} m) is not inside the tank "
                                 f"(0 to {size:g} m); expected 0 <= {axes[a]}_lo < {axes[a]}_hi <= {size:g}")
    elif s.plate is None:
        raise SceneError(f"{given}: the scene has no [plate] to place the fine level at; expected "
                         f"resolution.fine_region = [{', '.join(f'{a}_lo, {a}_hi' for a in axes)}] (m)")
    coarsest = s.level_dx(r.levels - 1)
    smallest = min(s.water_extent + (s.tank.water_depth,))
    if 4 * r.h_over_dx * coarsest > smallest:
        raise SceneError(f"{given}: the coarsest level's spacing, dx 2^(levels - 1) = {coarsest:g} m, is too coarse "
                         f"for the water ({smallest:g} m across at its smallest, two kernel supports needed); "
                         f"expected resolution.levels <= {_most_levels(s, smallest)}")
    boxes = s.level_boxes()
    for level in range(1, r.levels):
        if len(s.level_scene(level).fluid_lattice()) == 0:
            raise SceneError(f"{given}: level {level} (dx {s.level_dx(level):g} m) would hold no water, the boxes of "
                             f"the finer levels already cover the tank; expected resolution.levels <= {level}")
    if s.plate is not None and r.fine_region is not None:  # the plate's sweep, the next level's band and support clear
        clear = s.level_band(1) + 2 * r.h_over_dx * s.level_dx(1)
        half = s.plate_half_size
        lo = [c - b for c, b in zip(s.plate_centre, half[:-1])] + [s.plate_bottom(s.time.end)]
        hi = [c + b for c, b in zip(s.plate_centre, half[:-1])] + [s.plate_bottom0 + 2 * half[-1]]
        for a in range(s.dim):
            short = max(boxes[0][0][a] - (lo[a] - clear), (hi[a] + clear) - boxes[0][1][a])
            if short > 1e-9:
                raise SceneError(f"resolution.fine_region = {list(r.fine_region)!r}: the fine level's box misses "
                                 f"the plate's sweep along {axes[a]} ({lo[a]:g} to {hi[a]:g} m over the run) and the "
                                 f"next level's band and support around it ({clear:g} m) by {short:g} m; expected a "
                                 "box that holds them")
    for level in range(1, len(boxes)):
        need = s.level_band(level) + 2 * r.h_over_dx * s.level_dx(level)
        finer, box = boxes[level - 1], boxes[level]
        for a in range(s.dim):
            gaps = [finer[0][a] - box[0][a] if box[0][a] > -UNBOUNDED else math.inf,
                    box[1][a] - finer[1][a] if box[1][a] < UNBOUNDED else math.inf]
            if min(gaps) < need - 1e-12:
                raise SceneError(f"resolution.level_margin = {r.level_margin!r}: level {level}'s box reaches only "
                                 f"{min(gaps):g} m past level {level - 1}'s along {axes[a]}; its band and a kernel "
                                 f"support need {need:g} m; expected resolution.level_margin >= "
                                 f"{need / 2 ** (level - 1):g} (or fewer levels)")


def _most_levels(s: Scene, smallest: float) -> int:
    levels = 1
    while 4 * s.resolution.h_over_dx * s.level_dx(levels) <= smallest:
        levels += 1
    return levels


def check_geometry(s: Scene) -> None:
    """Relations between keys that no single key's range can express."""
    _check_dimensions(s)
    _check_water_extent(s)
    _check_resolution(s)
    _check_sound_speed(s)
    if s.plate is not None:
        _check_plate(s)
    if s.air is not None:
        _check_air(s)
    if s.resolution.symmetry:
        _check_symmetry(s)
    if s.resolution.levels > 1:
        _check_levels(s)
    if s.fluid.mixture == "bubbly":
        _check_bubbly(s)
    _check_scheme(s)
    _check_probes(s)
    _check_plate_map(s)


def _check_dimensions(s: Scene) -> None:
    """tank.width only in 3D, and the still surface below the tank's top."""
    d = s.dim
    if d == 3 and s.tank.width is None:
        raise SceneError("tank.width: missing; a 3D scene (scene.dim = 3) needs the tank width along y (m)")
    if d == 2 and s.tank.width is not None:
        raise SceneError(f"tank.width = {s.tank.width!r}: only 3D scenes have a width; remove it or set scene.dim = 3")
    if s.water_surface >= s.tank.height:
        raise SceneError(f"tank.water_depth = {s.tank.water_depth!r}: expected below tank.height = {s.tank.height!r}"
                         + (f" less the air layer beneath it (air.layer = {s.air.layer!r})" if s.water_base else ""))


def _water_sizes(s: Scene) -> dict[str, float]:
    """The water's sizes, each under the key that set it: a dry floor is no constraint on dx."""
    given = (s.tank.water_length, s.tank.water_width)
    sizes = {(w if g is not None else t): size
             for w, t, g, size in zip(WATER_SIZE_KEYS, TANK_SIZE_KEYS, given, s.water_extent)}
    sizes["tank.water_depth"] = s.tank.water_depth
    return sizes


def _check_resolution(s: Scene) -> None:
    """resolution.dx against the water: two kernel supports across its smallest size, and at
    most MAX_PARTICLES fluid particles."""
    sizes = _water_sizes(s)
    smallest_key = min(sizes, key=sizes.get)
    smallest = sizes[smallest_key]
    if 4 * s.h > smallest and smallest_key in WATER_SIZE_KEYS:
        raise SceneError(f"{smallest_key} = {smallest!r}: the water is too thin for the resolution; it must span "
                         f"at least two kernel supports (4 h = 4 resolution.h_over_dx resolution.dx = {4 * s.h:g} "
                         f"m, {4 * s.resolution.h_over_dx:g} particles), so expected {smallest_key} >= "
                         f"{4 * s.h:g} or resolution.dx <= {smallest / (4 * s.resolution.h_over_dx):g}")
    if 4 * s.h > smallest:
        raise SceneError(f"resolution.dx = {s.resolution.dx!r}: too coarse for the tank; the smallest water "
                         f"dimension ({smallest_key} = {smallest:g} m) must span at least two kernel supports "
                         f"(4 h = 4 resolution.h_over_dx dx = {4 * s.h:g} m), "
                         f"so expected dx <= {smallest / (4 * s.resolution.h_over_dx):g}")
    # Before anything computes s.lattice_counts: round() of an infinite ratio raises.
    ratios = [size / s.resolution.dx for size in sizes.values()]
    n_lattice = math.prod(s.lattice_counts) if all(math.isfinite(r) for r in ratios) else math.inf
    if n_lattice > MAX_PARTICLES:
        raise SceneError(f"resolution.dx = {s.resolution.dx!r}: too fine for the tank "
                         f"({', '.join(f'{k} = {v:g} m' for k, v in sizes.items())}); it gives {n_lattice:.3g} "
                         f"fluid particles, expected at most {MAX_PARTICLES} (32-bit particle indices)")


def _check_sound_speed(s: Scene) -> None:
    """A positive, finite sound speed (Brennen's where fluid.c0 names it), and so a positive acoustic time step."""
    try:
        c0 = s.c0
    except ZeroDivisionError:  # Brennen's alpha (rho_l (1 - alpha) + rho_g alpha) underflows to 0
        c0 = math.nan
    if not 0 < c0 < math.inf:
        f = s.fluid
        if isinstance(f.c0, str):
            raise SceneError(f"fluid.c0 = {f.c0!r}: Brennen's sound speed is {c0:g} m/s from fluid.aeration = "
                             f"{f.aeration!r}, fluid.mixture_pressure = {f.mixture_pressure!r}, fluid.polytropic_k = "
                             f"{f.polytropic_k!r}, fluid.rho0 = {f.rho0!r} and fluid.gas_density = "
                             f"{f.gas_density!r}; expected a positive sound speed")
        raise SceneError(f"fluid.c0 = {f.c0!r}: expected a positive sound speed")
    if not 0 < s.acoustic_dt < math.inf:
        raise SceneError(f"fluid.c0 = {c0:g} m/s: the time step time.cfl h / c0 = {s.acoustic_dt:g} s (time.cfl = "
                         f"{s.time.cfl!r}, h = resolution.h_over_dx dx = {s.h:g} m) is not a positive number")


def _check_plate(s: Scene) -> None:
    """The plate: its keys for the scene's dimension, inside the tank, over water, and a kernel
    support clear of the floor and of the tank's top."""
    d, p = s.dim, s.plate
    if d == 3 and p.depth is None:
        raise SceneError("plate.depth: missing; a 3D plate (scene.dim = 3) needs its extent along y (m)")
    if d == 2 and p.depth is not None:
        raise SceneError(f"plate.depth = {p.depth!r}: only 3D plates have a depth; remove it or set scene.dim = 3")
    if p.centre is not None and len(p.centre) != d - 1:
        raise SceneError(f"plate.centre = {list(p.centre)!r}: expected {d - 1} horizontal coordinate(s) "
                         f"(scene.dim = {d})")
    half = s.plate_half_size
    for axis, (c, hs, extent) in enumerate(zip(s.plate_centre, half, s.tank_extent)):
        if c - hs < -1e-12 or c + hs > extent + 1e-12:
            name = "xy"[axis]
            raise SceneError(f"plate.centre = {list(s.plate_centre)!r}: the plate ({PLATE_SIZE_KEYS[axis]} = "
                             f"{2 * hs:g} m) spans {name} = [{c - hs:g}, {c + hs:g}] m, outside the tank "
                             f"[0, {extent:g}] m ({TANK_SIZE_KEYS[axis]})")
    _check_water_under_plate(s)
    top = s.plate_bottom0 + p.thickness
    if s.plate_bottom0 < 2 * s.h:
        raise SceneError(f"plate.gap = {p.gap!r}: the plate's bottom face would start {s.plate_bottom0:g} m "
                         f"above the floor (tank.water_depth + plate.gap); expected at least one kernel support "
                         f"(2 h = 2 resolution.h_over_dx resolution.dx = {2 * s.h:g} m), "
                         f"so gap >= {2 * s.h - s.tank.water_depth:g}")
    if top + 2 * s.h > s.tank.height:
        raise SceneError(f"plate.gap = {p.gap!r}: the plate top ({top:g} m: tank.water_depth + plate.gap + "
                         f"plate.thickness) plus the kernel support (2 h = 2 resolution.h_over_dx resolution.dx = "
                         f"{2 * s.h:g} m) must stay below tank.height = {s.tank.height!r}")


def _check_scheme(s: Scene) -> None:
    """time.scheme = 'verlet' only without velocity-dependent forces; 'symplectic1' without the
    Shepard filter."""
    b = s.boundary
    t = s.time
    if t.scheme == "symplectic1" and t.shepard_every > 0:
        # the lagged scheme's one sweep per step is at the half step (Eq. 9.5): it never gathers
        # state n, on which the Shepard filter acts
        raise SceneError(f"time.scheme = 'symplectic1' does not combine with time.shepard_every = "
                         f"{t.shepard_every!r}: its one sweep per step is at the half step, where the Shepard "
                         "filter of state n cannot act; set time.shepard_every = 0 (numerics.preset = 'accurate' "
                         "does) or use time.scheme = 'symplectic'")
    if s.time.scheme == "verlet":
        # the leapfrog in time, u^{n+1} = u^{n-1} + 2 a^n dt, grows a parasitic mode under a force
        # that damps velocity; these terms are such forces (the coarse piston and plate run into
        # the density band or read 3x the acoustic pressure: tests/test_numerics_combinations.py)
        clashes = [k for k, on in (("boundary.plate_ghost_pressure = 'riemann'", b.plate_ghost_pressure == "riemann"),
                                   ("boundary.tank_ghost_pressure = 'riemann'", b.tank_ghost_pressure == "riemann"),
                                   (f"fluid.riemann_dissipation = {s.fluid.riemann_dissipation!r}",
                                    s.fluid.riemann_dissipation > 0)) if on]
        if clashes:
            raise SceneError(f"time.scheme = 'verlet' does not combine with {' and '.join(clashes)}: the Verlet "
                             "leapfrog is unstable under their velocity-dependent forces; use time.scheme = "
                             "'symplectic' (or 'euler')")


def _check_probes(s: Scene) -> None:
    """Each probe: a unique identifier as its name, and its position on the plate's bottom face
    (on_plate) or inside the tank."""
    names = [pr.name for pr in s.probes]
    for pr in s.probes:
        if names.count(pr.name) > 1:
            raise SceneError(f"probes: the name {pr.name!r} is used twice")
        if not pr.name.isidentifier():
            raise SceneError(f"probes: name {pr.name!r}: expected letters, digits and underscores")
        if pr.on_plate:
            _check_plate_probe(s, pr)
        else:
            _check_tank_probe(s, pr)


def _check_plate_probe(s: Scene, pr: Probe) -> None:
    """A probe on the plate: a plate, and offsets from its centre within its bottom face."""
    d = s.dim
    if s.plate is None:
        raise SceneError(f"probes.{pr.name}.on_plate = true: the scene has no [plate]")
    if len(pr.position) != d - 1:
        raise SceneError(f"probes.{pr.name}.position = {list(pr.position)!r}: expected {d - 1} offset(s) "
                         f"from the plate centre along the bottom face (scene.dim = {d})")
    for axis, (off, hs) in enumerate(zip(pr.position, s.plate_half_size)):
        if abs(off) > hs + 1e-12:
            raise SceneError(f"probes.{pr.name}.position = {list(pr.position)!r}: outside the plate's "
                             f"bottom face (half width {hs:g} m, {PLATE_SIZE_KEYS[axis]} / 2)")


def _check_tank_probe(s: Scene, pr: Probe) -> None:
    """A fixed probe: dim coordinates, inside the tank."""
    d = s.dim
    if len(pr.position) != d:
        raise SceneError(f"probes.{pr.name}.position = {list(pr.position)!r}: expected {d} coordinates "
                         f"(scene.dim = {d})")
    box = s.tank_extent + (s.tank.height,)
    keys = TANK_SIZE_KEYS[:d - 1] + ("tank.height",)
    axes = ("x", "y")[:d - 1] + ("z",)
    for x, e, k, axis in zip(pr.position, box, keys, axes):
        if not 0 <= x <= e:
            raise SceneError(f"probes.{pr.name}.position = {list(pr.position)!r}: outside the tank "
                             f"({axis} = {x:g} m, expected 0 to {k} = {e:g})")


def _check_plate_map(s: Scene) -> None:
    """output.plate_map: a plate, and a count per horizontal axis."""
    d = s.dim
    if s.output.plate_map:
        if s.plate is None:
            raise SceneError(f"output.plate_map = {list(s.output.plate_map)!r}: the scene has no [plate]")
        if len(s.output.plate_map) != d - 1:
            raise SceneError(f"output.plate_map = {list(s.output.plate_map)!r}: expected {d - 1} count(s), "
                             f"one per horizontal axis of the plate (scene.dim = {d})")
