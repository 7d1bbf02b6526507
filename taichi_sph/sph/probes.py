"""Pressure probes: named points, fixed in space or riding on the plate's bottom face.

A probe's pressure is the Shepard-normalised SPH sum of fluid and ghost pressures
(fluid.FluidModel.interpolate). A probe on the plate sits a hair (1e-3 h) below the bottom
face, on the fluid side, so it sees the fluid under the plate and the bottom face's ghosts
and nothing across the plate. Samples accumulate in a device buffer of `chunk` rows that
the solver copies out every `chunk` steps: one host transfer per chunk, not per step.

The plate's pressure map (scene output.plate_map) is a grid of extra points riding on the
bottom face, after the named probes in the same set: one sampling loop serves both.
"""


import numpy as np
import taichi as ti


@ti.data_oriented
class ProbeSet:
    """Named probes (`names`, the first `n` points) and `map_points` more riding on the plate."""

    def __init__(self, scene, fluid, names, positions, on_plate, chunk: int, map_offsets=()):
        self.fluid = fluid
        self.dim = scene.dim
        self.names = tuple(names)
        self.n = len(self.names)
        self.map_points = len(map_offsets)
        self.n_points = self.n + self.map_points
        self.chunk = chunk
        real = fluid.p.real
        positions = list(positions) + [tuple(o) for o in map_offsets]
        on_plate = list(on_plate) + [True] * self.map_points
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
        if scene.output.plate_map:
            grids = np.meshgrid(*scene.plate_map_offsets(), indexing="ij")
            offsets = np.stack([g.ravel() for g in grids], axis=1)
        return cls(scene, fluid, [p.name for p in scene.probes], [p.position for p in scene.probes],
                   [p.on_plate for p in scene.probes], scene.output.probe_chunk, offsets)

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

    def locations(self, plate_bottom: float) -> np.ndarray:
        """Probe positions (n, dim) in metres for a given plate height (host side)."""
        pts = self.point.to_numpy()[: self.n].astype(float)
        flags = self.on_plate.to_numpy()[: self.n].astype(bool)
        for k in np.flatnonzero(flags):
            pts[k, : self.dim - 1] += self.plate_centre
            pts[k, self.dim - 1] = plate_bottom - self.below_face
        return pts
