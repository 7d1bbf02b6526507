"""A scene's values and the quantities derived from them: `Scene`, its plate velocity table and
the bubbly mixture's sound speed.

Apart from the loader (config/scene.py, which builds a Scene from TOML and re-exports it as
config.scene.Scene) so that the physical checks (config/checks.py) can read a Scene without
importing the loader that runs them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from taichi_sph.config.keys import (
    SECTIONS,
    Air,
    Boundary,
    Fluid,
    Limits,
    Numerics,
    Output,
    Plate,
    Probe,
    Resolution,
    SceneInfo,
    Tank,
    Time,
)

# resolution.symmetry's axis names, by axis: x, then y (3D); the vertical axis has no mirror plane
SYMMETRY_AXIS_NAMES = ("x", "y")


def brennen_sound_speed(alpha: float, p: float, k: float = 1.0, rho_liquid: float = 1000.0,
                        rho_gas: float = 1.2) -> float:
    """Sound speed of a bubbly mixture (Brennen 1995): 1/c^2 = alpha/(k p) (rho_l (1-alpha) + rho_g alpha)."""
    if alpha <= 0:
        return math.inf
    return math.sqrt(k * p / (alpha * (rho_liquid * (1 - alpha) + rho_gas * alpha)))


def _full(scene, position) -> tuple[float, ...]:
    """A fixed probe's position with every axis (a shorter one is padded with zeros)."""
    return tuple(position) + (0.0,) * (scene.dim - len(position))


@dataclass(frozen=True)
class VelocityTable:
    """A downward plate velocity against time, interpolated linearly; constant beyond its ends."""
    time: np.ndarray
    velocity: np.ndarray

    def at(self, t: float) -> float:
        return float(np.interp(t, self.time, self.velocity))

    def displacement(self, t: float) -> float:
        """Downward travel since t = 0: the exact integral of the piecewise-linear velocity."""
        ts = np.concatenate(([0.0], self.time[(self.time > 0) & (self.time < t)], [t]))
        vs = np.interp(ts, self.time, self.velocity)
        return float(np.sum(0.5 * (vs[1:] + vs[:-1]) * np.diff(ts)))


# resolution.levels (docs/physics.md §8.8): a level's band, the particles past the edge of the
# region it computes whose state the neighbouring level gives it, is this many kernel supports
# (2 h_l each) and one spacing wide: those an active particle sees (one support) have a full
# support of their own, so their rates within a step are the level's
LEVEL_BAND_SUPPORTS = 2
UNBOUNDED = 1.0e30  # a box face on or past a wall or the tank's top: no level boundary there


@dataclass(frozen=True)
class LevelRegion:
    """Where level `level` of resolution.levels holds particles: the box `outer` (its own box,
    R_l, grown by its band; the whole tank for the coarsest) less the box `hole` (the finer
    level's box R_{l-1} shrunk by the band; empty for the finest). It computes inside R_l
    (`box`) and outside R_{l-1} (`inner`); the rest is its band. Boxes are (lo, hi) tuples,
    every axis, UNBOUNDED on faces that are no level boundary."""
    level: int
    box: tuple[tuple[float, ...], tuple[float, ...]]
    inner: tuple[tuple[float, ...], tuple[float, ...]] | None
    outer: tuple[tuple[float, ...], tuple[float, ...]]
    hole: tuple[tuple[float, ...], tuple[float, ...]] | None
    planes_at: tuple[float, ...] | None = None  # the mirror planes' positions (a coarser level has no plate)

    def holds(self, pos: np.ndarray) -> np.ndarray:
        """Which of the positions (n, dim) this level holds a particle at (numpy)."""
        keep = _inside(pos, self.outer)
        return keep if self.hole is None else keep & ~_inside(pos, self.hole)

    def computes(self, pos: np.ndarray) -> np.ndarray:
        """Which of the positions (n, dim) lie where this level computes (numpy twin of levels.computes)."""
        keep = _inside(pos, self.box)
        return keep if self.inner is None else keep & ~_inside(pos, self.inner)


def _inside(pos: np.ndarray, box) -> np.ndarray:
    lo, hi = (np.asarray(b, dtype=float) for b in box)
    return np.all((pos >= lo) & (pos <= hi), axis=1)


def _grown(box, by: float):
    """A box's faces moved out by `by` (in for negative), unbounded faces kept unbounded."""
    lo, hi = box
    return (tuple(v if v <= -UNBOUNDED else v - by for v in lo), tuple(v if v >= UNBOUNDED else v + by for v in hi))


@dataclass(frozen=True)
class Scene:
    """A validated scene and its derived quantities. Build it with config.scene.load or from_dict."""
    info: SceneInfo
    tank: Tank
    resolution: Resolution
    fluid: Fluid
    plate: Plate | None
    time: Time
    boundary: Boundary
    limits: Limits
    output: Output
    probes: tuple[Probe, ...]
    numerics: Numerics = Numerics()
    air: Air | None = None
    text: str = ""
    source: str = "<scene>"
    velocity_table: VelocityTable | None = None
    level_region: LevelRegion | None = None  # set on one level's own scene (level_scene), never by a file

    # -- derived quantities ------------------------------------------------------------
    @property
    def dim(self) -> int:
        return self.info.dim

    @property
    def h(self) -> float:
        """Smoothing length; the Wendland kernel's support radius is 2h."""
        return self.resolution.h_over_dx * self.resolution.dx

    @property
    def skin(self) -> float:
        """Neighbour-list skin (m): lists reach 2h + skin."""
        return self.resolution.skin_over_dx * self.resolution.dx

    @property
    def c0(self) -> float:
        if isinstance(self.fluid.c0, str):
            c = brennen_sound_speed(self.fluid.aeration, self.fluid.mixture_pressure, self.fluid.polytropic_k,
                                    self.fluid.rho0, self.fluid.gas_density)
            return self.fluid.water_sound_speed if math.isinf(c) else c
        return float(self.fluid.c0)

    @property
    def tank_extent(self) -> tuple[float, ...]:
        """Horizontal tank sizes (x) or (x, y)."""
        return (self.tank.length,) if self.dim == 2 else (self.tank.length, self.tank.width)

    @property
    def symmetry_axes(self) -> tuple[int, ...]:
        """The horizontal axes (0: x, 1: y) of resolution.symmetry's mirror planes, in order; ()
        when the whole tank is computed. Each plane passes through the plate's centre, and only
        the part of the tank on its high side is computed (docs/physics.md §8.7)."""
        return tuple(sorted({SYMMETRY_AXIS_NAMES.index(n) for n in self.resolution.symmetry
                             if n in SYMMETRY_AXIS_NAMES[:self.dim - 1]}))

    @property
    def domain_low(self) -> tuple[float, ...]:
        """Per horizontal axis the low face of the computed domain: the wall at 0, or a mirror
        plane's position (the plate's centre) on an axis of resolution.symmetry."""
        axes = self.symmetry_axes
        if not axes:
            return (0.0,) * (self.dim - 1)
        centre = self.plate_centre if self.plate is not None else self.level_region.planes_at
        return tuple(float(centre[a]) if a in axes else 0.0 for a in range(self.dim - 1))

    def whole(self) -> Scene:
        """This scene with resolution.symmetry off: the whole tank (what a symmetric run's
        frames hold, Simulation.frame)."""
        return dataclasses.replace(self, resolution=dataclasses.replace(self.resolution, symmetry=()))

    # -- resolution.levels (docs/physics.md §8.8) ----------------------------------------
    @property
    def levels(self) -> int:
        return self.resolution.levels

    def level_dx(self, level: int) -> float:
        return self.resolution.dx * 2 ** level

    def level_band(self, level: int) -> float:
        """The width of level `level`'s band (LEVEL_BAND_SUPPORTS kernel supports and one spacing)."""
        dx = self.level_dx(level)
        return (2 * LEVEL_BAND_SUPPORTS * self.resolution.h_over_dx + 1) * dx

    def fine_box(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The fine level's box as given (resolution.fine_region), or the default from the plate:
        its span and a plate width on each side (or the next level's band and kernel support,
        if wider), from its deepest bottom (at time.end) as far down, up to the tank's top."""
        r = self.resolution
        if r.fine_region is not None:
            v = r.fine_region
            return tuple(v[0::2]), tuple(v[1::2])
        assert self.plate is not None
        half = self.plate_half_size[:-1]
        # a plate width, and at least the next level's band and kernel support (a coarse level
        # next to a small plate)
        clear = self.level_band(1) + 2 * self.resolution.h_over_dx * self.level_dx(1)
        margin = max(min(2 * b for b in half), clear)
        lo = tuple(c - b - margin for c, b in zip(self.plate_centre, half))
        hi = tuple(c + b + margin for c, b in zip(self.plate_centre, half))
        deepest = self.plate_bottom(self.time.end)
        return lo + (deepest - margin,), hi + (self.tank.height,)

    @property
    def default_level_margin(self) -> float:
        """resolution.level_margin's default: twice the least a level boundary needs (the next
        level's band and kernel support, _check_levels)."""
        return 2 * (self.level_band(1) + 2 * self.resolution.h_over_dx * self.level_dx(1))

    def level_boxes(self) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
        """R_0 .. R_{levels-2}: the fine box, then each grown by resolution.level_margin (doubled
        at each level); faces on or past a wall, a mirror plane or the top are unbounded."""
        lo, hi = self.fine_box()
        margin = self.resolution.level_margin if self.resolution.level_margin is not None else self.default_level_margin
        walls_lo = self.domain_low + (0.0,)
        walls_hi = self.tank_extent + (self.tank.height,)
        sizes = self.water_extent + (self.tank.water_depth,)
        boxes = []
        for level in range(self.levels - 1):
            grow = margin * (2 ** level - 1)
            # faces on the cell faces of the coarser level's lattice, outward: no particle of
            # either level starts on a level boundary
            cell = [size / max(1, round(size / self.level_dx(level + 1))) for size in sizes]
            box_lo = tuple(math.floor((v - grow - b) / c + 1e-9) * c + b
                           for v, c, b in zip(lo, cell, (0.0,) * (self.dim - 1) + (self.water_base,)))
            box_hi = tuple(math.ceil((v + grow - b) / c - 1e-9) * c + b
                           for v, c, b in zip(hi, cell, (0.0,) * (self.dim - 1) + (self.water_base,)))
            box_lo = tuple(-UNBOUNDED if v <= w + 1e-9 else v for v, w in zip(box_lo, walls_lo))
            box_hi = tuple(UNBOUNDED if v >= w - 1e-9 else v for v, w in zip(box_hi, walls_hi))
            boxes.append((box_lo, box_hi))
        return boxes

    def level_regions(self) -> list[LevelRegion]:
        """Each level's LevelRegion, finest first."""
        boxes = self.level_boxes()
        whole = ((-UNBOUNDED,) * self.dim, (UNBOUNDED,) * self.dim)
        regions = []
        for level in range(self.levels):
            box = boxes[level] if level < len(boxes) else whole
            inner = boxes[level - 1] if level > 0 else None
            band = self.level_band(level)
            regions.append(LevelRegion(level, box, inner, _grown(box, band),
                                       None if inner is None else _grown(inner, -band)))
        return regions

    def level_scene(self, level: int) -> Scene:
        """Level `level`'s own scene: spacing dx 2^level, the particles of its LevelRegion only,
        the probes at points it computes (the plate, its probes and its map on the finest only)."""
        region = self.level_regions()[level]
        if self.symmetry_axes:
            region = dataclasses.replace(region, planes_at=self.plate_centre)
        probes = tuple(p for p in self.probes
                       if (level == 0 if p.on_plate else region.computes(np.array([_full(self, p.position)]))[0]))
        output = self.output if level == 0 else dataclasses.replace(self.output, plate_map=())
        resolution = dataclasses.replace(self.resolution, dx=self.level_dx(level), levels=1, fine_region=None,
                                         level_margin=None)
        # the plate and what it sweeps lie inside the finest level's box (checks): the coarser
        # levels have no plate
        plate = self.plate if level == 0 else None
        return dataclasses.replace(self, resolution=resolution, probes=probes, output=output, level_region=region,
                                   plate=plate, velocity_table=self.velocity_table if level == 0 else None)

    @property
    def water_extent(self) -> tuple[float, ...]:
        """Horizontal sizes of the still water (x) or (x, y), from the walls at 0: the tank's
        unless tank.water_length (and water_width) leave dry floor."""
        length = self.tank.water_length if self.tank.water_length is not None else self.tank.length
        if self.dim == 2:
            return (length,)
        return (length, self.tank.water_width if self.tank.water_width is not None else self.tank.width)

    @property
    def has_dry_floor(self) -> bool:
        """Whether the still water leaves part of the floor dry (a dam break)."""
        return any(w < e for w, e in zip(self.water_extent, self.tank_extent))

    @property
    def lattice_counts(self) -> tuple[int, ...]:
        """Fluid particles along each axis of the initial block."""
        sizes = self.water_extent + (self.tank.water_depth,)
        return tuple(max(1, round(s / self.resolution.dx)) for s in sizes)

    @property
    def lattice_spacing(self) -> tuple[float, ...]:
        """Per-axis spacing: each length divided by its rounded particle count (= dx when it divides)."""
        sizes = self.water_extent + (self.tank.water_depth,)
        return tuple(s / n for s, n in zip(sizes, self.lattice_counts))

    @functools.cached_property
    def n_water(self) -> int:
        return len(self.fluid_lattice())

    @functools.cached_property
    def n_fluid(self) -> int:
        """Every particle of the fluid phases: the water's, then the air's (slots n_water on)."""
        return self.n_water + (len(self.air_lattice()) if self.air is not None else 0)

    @property
    def water_base(self) -> float:
        """Height of the water's bottom: the floor, or the top of an air layer beneath it."""
        return self.air.layer if self.air is not None and self.air.side == "below" else 0.0

    @property
    def water_surface(self) -> float:
        """Height of the still surface (tank.water_depth above the water's base)."""
        return self.water_base + self.tank.water_depth if self.water_base else self.tank.water_depth

    def air_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of the initial air region (scene with [air])."""
        assert self.air is not None
        a = self.air
        centre = np.array(self.plate_centre if self.plate is not None else tuple(e / 2 for e in self.tank_extent))
        half = np.array(self.tank_extent) / 2 if a.width is None else np.full(self.dim - 1, a.width / 2)
        lo = np.append(np.maximum(centre - half, 0.0), 0.0 if a.side == "below" else self.water_surface)
        hi = np.append(np.minimum(centre + half, self.tank_extent), a.layer if a.side == "below"
                       else self.water_surface + a.layer)
        return lo, hi

    def air_lattice(self) -> np.ndarray:
        """Initial air positions, (n_air, dim): the air box on a lattice of spacing dx (x fastest),
        less the sites within dx/2 of the plate."""
        lo, hi = self.air_box()
        counts = [max(1, round((b - a) / self.resolution.dx)) for a, b in zip(lo, hi)]
        axes = [a + (np.arange(n) + 0.5) * (b - a) / n for a, b, n in zip(lo, hi, counts)]
        grids = np.meshgrid(*axes, indexing="ij")
        pos = np.stack([g.ravel(order="F") for g in grids], axis=1)
        if self.plate is not None:
            centre = np.array(self.plate_centre + (self.plate_bottom0 + self.plate.thickness / 2,))
            reach = np.array(self.plate_half_size) + self.resolution.dx / 2
            pos = pos[~np.all(np.abs(pos - centre) < reach, axis=1)]
        return pos

    @property
    def air_particle_mass(self) -> float:
        """Each air particle's mass: rho0_air times its lattice cell."""
        lo, hi = self.air_box()
        counts = [max(1, round((b - a) / self.resolution.dx)) for a, b in zip(lo, hi)]
        return self.air.rho0 * float(np.prod([(b - a) / n for a, b, n in zip(lo, hi, counts)]))

    @property
    def particle_mass(self) -> float:
        """rho0 times the lattice cell; a bubbly mixture's rho_m0 = (1 - alpha) rho0 + alpha rho_gas."""
        f = self.fluid
        rho = f.rho0
        if f.mixture == "bubbly" and f.aeration > 0:
            rho = (1.0 - f.aeration) * f.rho0 + f.aeration * f.gas_density
        return rho * float(np.prod(self.lattice_spacing))

    @property
    def acoustic_dt(self) -> float:
        """The time-step bound C h / c0 at rest (the CFL part of the limit)."""
        return self.time.cfl * self.h / self.c0

    @property
    def plate_centre(self) -> tuple[float, ...]:
        assert self.plate is not None
        return self.plate.centre if self.plate.centre is not None else tuple(e / 2 for e in self.tank_extent)

    @property
    def plate_half_size(self) -> tuple[float, ...]:
        """Half extents of the plate box along every axis, vertical last."""
        assert self.plate is not None
        horizontal = (self.plate.width,) if self.dim == 2 else (self.plate.width, self.plate.depth)
        return tuple(s / 2 for s in horizontal) + (self.plate.thickness / 2,)

    @property
    def plate_bottom0(self) -> float:
        assert self.plate is not None
        return self.water_surface + self.plate.gap

    @property
    def largest_plate_speed(self) -> float:
        """The largest downward plate speed the scene prescribes (m/s); 0 without a plate."""
        if self.plate is None:
            return 0.0
        if self.velocity_table is not None:
            return float(max(abs(v) for v in self.velocity_table.velocity))
        return float(self.plate.velocity)

    def plate_velocity(self, t: float) -> float:
        """Downward plate speed at time t."""
        if self.plate is None:
            return 0.0
        return self.velocity_table.at(t) if self.velocity_table is not None else self.plate.velocity

    def plate_bottom(self, t: float) -> float:
        """Height of the plate's bottom face at time t (exact for constant and tabulated speeds)."""
        travel = (self.velocity_table.displacement(t) if self.velocity_table is not None
                  else self.plate.velocity * t)
        return self.plate_bottom0 - travel

    def plate_map_offsets(self) -> list[np.ndarray]:
        """Per horizontal axis, the map probes' offsets from the plate centre: the centres of
        n equal strips across the bottom face (25 over 0.25 m puts probes at 0 and +-0.1 m)."""
        return [(np.arange(n) + 0.5) * (2 * half / n) - half
                for n, half in zip(self.output.plate_map, self.plate_half_size)]

    def derived(self) -> dict[str, float]:
        """Derived quantities, as recorded in the output file's attributes."""
        return dict(h=self.h, particle_mass=self.particle_mass, c0=self.c0, acoustic_dt=self.acoustic_dt,
                    n_fluid=self.n_fluid, support_radius=2 * self.h)

    def flat(self) -> dict[str, Any]:
        """All values as {"section.key": value} (probes as probes.<name>.<key>)."""
        out: dict[str, Any] = {}
        for section in SECTIONS:
            obj = getattr(self, "info" if section == "scene" else section)
            if obj is None:
                continue
            for f in dataclasses.fields(obj):
                value = getattr(obj, f.name)
                if value is not None:
                    out[f"{section}.{f.name}"] = value
        for p in self.probes:
            out[f"probes.{p.name}.position"] = p.position
            out[f"probes.{p.name}.on_plate"] = p.on_plate
        return out

    def fluid_lattice(self) -> np.ndarray:
        """Initial fluid positions, (n_fluid, dim): a block of cells centred on the lattice, x fastest,
        filling the still water's extent (water_extent: the whole floor unless tank.water_length
        or water_width leave some dry) from the walls at 0 up to tank.water_depth (above the
        water's base: the floor, or an air layer beneath it).

        A submerged plate (negative gap) displaces the lattice sites within dx/2 of its box, so
        that no particle starts inside it or closer to a face than the lattice spacing allows.
        With resolution.symmetry, only the sites on the high side of each mirror plane (half or
        a quarter of the block, in the same order). With resolution.levels, every level's
        (level_scene), finest first."""
        if self.levels > 1:
            return np.concatenate([self.level_scene(level).fluid_lattice() for level in range(self.levels)])
        axes = [(np.arange(n) + 0.5) * s for n, s in zip(self.lattice_counts, self.lattice_spacing)]
        grids = np.meshgrid(*axes, indexing="ij")
        pos = np.stack([g.ravel(order="F") for g in grids], axis=1)
        if self.water_base:  # the column stands on an air layer (the gas piston)
            pos[:, -1] += self.water_base
        if self.plate is not None and self.plate.gap < 0:
            centre = np.array(self.plate_centre + (self.plate_bottom0 + self.plate.thickness / 2,))
            reach = np.array(self.plate_half_size) + self.resolution.dx / 2
            pos = pos[~np.all(np.abs(pos - centre) < reach, axis=1)]
        low = self.domain_low if self.symmetry_axes else ()
        for a in self.symmetry_axes:
            pos = pos[pos[:, a] > low[a]]  # the high side of the mirror plane (none sits on it: checks)
        if self.level_region is not None:  # one level of resolution.levels: its own particles
            pos = pos[self.level_region.holds(pos)]
        return pos
