"""Pressure probes: named points, fixed in space or riding on the plate's bottom face.

A probe's pressure is the Shepard-normalised SPH sum of fluid and ghost pressures
(fluid.FluidModel.interpolate). A probe on the plate sits a hair (1e-3 h) below the bottom
face, on the fluid side, so it sees the fluid under the plate and the bottom face's ghosts
and nothing across the plate. Samples accumulate in a device buffer of `chunk` rows that
the solver copies out every `chunk` steps: one host transfer per chunk, not per step.

The plate's pressure map (scene output.plate_map) is a grid of extra points riding on the
bottom face, after the named probes in the same set: one sampling loop serves both.

With resolution.symmetry only the part of the tank on the high side of each mirror plane is
computed: a point on the other side is read at its mirror point, its twin (a plate probe's
offset along the plane's axis taken positive, a fixed probe's coordinate reflected in the
plane; a plate-map strip read as its mirror strip), and each distinct point is sampled once:
`columns` gives, for every named probe and map point, its sampled point, so the probes and the
map come out whole, and twins (P1 and P3) equal to the bit.
"""


import numpy as np
import taichi as ti


@ti.data_oriented
class ProbeSet:
    """Named probes (`names`, the first `n` points) and `map_points` more riding on the plate."""

    def __init__(self, scene, fluid, names, positions, on_plate, chunk: int, map_offsets=(), map_sampled=None):
        """map_sampled: with resolution.symmetry, the offsets each map point is read at (its
        mirror point on the computed side), else None (map_offsets themselves)."""
        self.fluid = fluid
        self.dim = scene.dim
        self.names = tuple(names)
        self.n = len(self.names)
        self.map_points = len(map_offsets)
        self.chunk = chunk
        real = fluid.p.real
        self.named_points = [tuple(p) for p in positions]  # as the scene gives them (locations)
        self.named_on_plate = [bool(p) for p in on_plate]
        on_plate = list(on_plate) + [True] * self.map_points
        self.columns = None  # each named probe's and map point's sampled point: all their own
        if scene.symmetry_axes:
            wanted = [mirrored(scene, p, plate) for p, plate in zip(positions, on_plate)]
            wanted += [(tuple(float(v) for v in o), True) for o in (() if map_sampled is None else map_sampled)]
            distinct = list(dict.fromkeys(wanted))
            self.columns = np.array([distinct.index(w) for w in wanted], dtype=np.int64)
            positions, on_plate = [w[0] for w in distinct], [w[1] for w in distinct]
        else:
            positions = list(positions) + [tuple(o) for o in map_offsets]
        self.n_points = len(positions)  # points sampled on the device
        n = max(self.n_points, 1)  # Taichi fields cannot be empty
        self.point = ti.types.vector(self.dim, real).field(shape=n)
        self.on_plate = ti.field(ti.i32, n)
        self.buffer = ti.field(real, (chunk, n))
        self.plate_centre = tuple(scene.plate_centre) if scene.plate is not None else (0.0,) * (self.dim - 1)
        self.below_face = 1e-3 * scene.h  # well above f32 rounding at tank heights
        if self.n_points:
            pts = np.zeros((n, self.dim))
            flags = np.zeros(n, dtype=np.int32)
            for k, (pos, plate) in enumerate(zip(positions, on_plate)):
                pts[k, :len(pos)] = pos
                flags[k] = int(plate)
            self.point.from_numpy(pts.astype(np.float32 if real == ti.f32 else np.float64))
            self.on_plate.from_numpy(flags)

    @classmethod
    def named(cls, scene, fluid):
        """The scene's [[probes]], then its plate map's points (x-major: the last axis fastest)."""
        offsets = ()
        sampled = None
        if scene.output.plate_map:
            per_axis = scene.plate_map_offsets()
            grids = np.meshgrid(*per_axis, indexing="ij")
            offsets = np.stack([g.ravel() for g in grids], axis=1)
            if scene.symmetry_axes:  # strip k of n across a plane is read as its mirror strip n - 1 - k
                mirrored_axes = [o[np.maximum(np.arange(len(o)), len(o) - 1 - np.arange(len(o)))]
                                 if a in scene.symmetry_axes else o for a, o in enumerate(per_axis)]
                grids = np.meshgrid(*mirrored_axes, indexing="ij")
                sampled = np.stack([g.ravel() for g in grids], axis=1)
        return cls(scene, fluid, [p.name for p in scene.probes], [p.position for p in scene.probes],
                   [p.on_plate for p in scene.probes], scene.output.probe_chunk, offsets, sampled)

    @ti.func
    def location(self, j, plate_bottom):
        x = self.point[j]
        if self.on_plate[j]:
            for a in ti.static(range(self.dim - 1)):
                x[a] = self.plate_centre[a] + self.point[j][a]
            x[self.dim - 1] = plate_bottom - self.below_face
        return x

    @ti.func
    def sample(self, row, plate_bottom):
        ti.loop_config(serialize=True)  # a few dozen points: cheaper than waking the thread pool
        for j in range(self.n_points):
            value, _ = self.fluid.interpolate(self.location(j, plate_bottom), plate_bottom)
            self.buffer[row, j] = value

    def take(self, buffer: np.ndarray) -> np.ndarray:
        """Rows of sampled points -> rows of every named probe, then every map point."""
        return buffer if self.columns is None else buffer[:, self.columns]

    def locations(self, plate_bottom: float) -> np.ndarray:
        """Probe positions (n, dim) in metres for a given plate height (host side): where the
        scene puts them (with resolution.symmetry, a probe read at its twin keeps its own)."""
        if self.columns is None:
            pts = self.point.to_numpy()[: self.n].astype(float)
            flags = self.on_plate.to_numpy()[: self.n].astype(bool)
        else:
            pts = np.zeros((self.n, self.dim))
            for k, p in enumerate(self.named_points):
                pts[k, :len(p)] = p
            pts = pts.astype(self.point.to_numpy().dtype).astype(float)
            flags = np.array(self.named_on_plate, dtype=bool)
        for k in np.flatnonzero(flags):
            pts[k, : self.dim - 1] += self.plate_centre
            pts[k, self.dim - 1] = plate_bottom - self.below_face
        return pts


def mirrored(scene, position, on_plate: bool) -> tuple[tuple[float, ...], bool]:
    """A probe's point on the computed side of resolution.symmetry's planes: a plate probe's
    offset from the centre along a plane's axis made positive, a fixed probe's coordinate on
    the low side reflected in the plane."""
    x = [float(v) for v in position]
    low = scene.domain_low
    for a in scene.symmetry_axes:
        if on_plate:
            x[a] = abs(x[a])
        elif x[a] < low[a]:
            x[a] = 2 * low[a] - x[a]
    return tuple(x), bool(on_plate)
