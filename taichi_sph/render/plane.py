"""Frames of a vertical plane: the 2D tank, or in 3D the slice through the plate's centre.

Two looks:

* contour: a kernel asks the solver's Shepard-normalised SPH interpolation
  (Simulation.phases.interpolate_water, fluid and ghost neighbours, nothing seen across the plate)
  for the pressure at every pixel's centre; pixels whose kernel sum shows no water keep the
  background colour. The neighbour grid must describe the current state, so draw() runs
  sim.prepare_sorted() first.
* particles (2D only): one dot per fluid particle, coloured by pressure or speed, read from
  the slot-order state (no grid needed).

A frame is made in two passes: `sample` finds what each pixel shows (background, wall, bar or
water, and the water's pressure) and each dot's value; the colour range is then chosen from
those values (ranges.py: the range of a still is the field's own) and `colour` turns them into
colours. The backdrop is the same either way: background, tank walls and floor outside the
water in grey, the colour bar; GGUI then draws the plate on top as two triangles. Every
field is allocated once here: GGUI caches staging buffers per field object.
"""


import numpy as np
import taichi as ti

from taichi_sph.render import colours
from taichi_sph.render.options import QUANTITY_CODE
from taichi_sph.sph.particles import FLUID

# what a pixel shows (PlaneRenderer.kind)
BACKGROUND, WALL, BAR, WATER = 0, 1, 2, 3
MIN_PLATE_PX = 2.0  # the plate is 0.012 m thick: keep it visible in coarse frames
DOT_FRACTION = 0.45  # dot radius over dx: neighbouring dots almost touch


@ti.data_oriented
class PlaneRenderer:
    def __init__(self, sim, layout, colormap, slice_y: float | None = None):
        s = sim.scene
        self.sim = sim
        self.dim = s.dim
        self.fluid = sim.fluid
        self.phases = sim.phases
        self.particles = sim.particles
        self.layout = layout
        self.cmap = colormap
        self.slice_y = float(slice_y if slice_y is not None else 0.0)
        self.n_fluid = sim.particles.n_fluid
        self.min_volume = float(sim.fluid.min_volume_fraction)
        self.tank_length = float(s.tank.length)
        self.domain_top = float(s.tank.height)
        self.has_plate = s.plate is not None
        self.surface = s.water_surface  # the still surface z0, the zero of the height colouring
        # the layout as plain numbers: kernels take them as compile-time constants
        self.plot = (layout.plot.x0, layout.plot.y0, layout.plot.x1, layout.plot.y1)
        self.bar = (layout.bar.x0, layout.bar.y0, layout.bar.x1, layout.bar.y1)
        self.world_lo = tuple(float(v) for v in layout.world_lo)
        self.scale = float(layout.scale)
        self.size = (layout.width, layout.height)
        self.world_bounds = tuple(float(v) for v in layout.world_bounds())
        self.background = colours.for_image(colours.BACKGROUND)
        self.wall = colours.for_image(colours.WALL)
        self.dot_radius = max(DOT_FRACTION * s.resolution.dx * layout.scale, 1.0) / layout.height

        self.image = ti.Vector.field(3, ti.f32, (layout.width, layout.height))
        self.kind = ti.field(ti.i32, (layout.width, layout.height))  # BACKGROUND, WALL, BAR or WATER
        self.value = ti.field(ti.f32, (layout.width, layout.height))  # water: pressure (Pa); bar: 0..1
        self.plate_vertices = ti.Vector.field(2, ti.f32, 6)
        self.dots = ti.Vector.field(2, ti.f32, self.n_fluid)
        self.dot_values = ti.field(ti.f32, self.n_fluid)  # pressure or speed; NaN: not in view
        self.dot_colours = ti.Vector.field(3, ti.f32, self.n_fluid)

    # -- kernels ------------------------------------------------------------------------------
    @ti.func
    def world_point(self, x, z):
        p = ti.Vector.zero(self.particles.real, self.dim)
        p[0] = x
        p[self.dim - 1] = z
        if ti.static(self.dim == 3):
            p[1] = self.slice_y
        return p

    @ti.kernel
    def sample(self, plate_bottom: float, contour: ti.template(), walls: ti.template()):
        """What each pixel shows: background, the colour bar, (when `walls`) the tank walls and
        floor, and (when `contour`) water with its interpolated pressure."""
        plot, bar, lo, scale = ti.static(self.plot, self.bar, self.world_lo, self.scale)
        for i, j in self.kind:
            kind, value = BACKGROUND, 0.0
            if plot[0] <= i < plot[2] and plot[1] <= j < plot[3]:
                x = lo[0] + (i - plot[0] + 0.5) / scale
                z = lo[1] + (j - plot[1] + 0.5) / scale
                if ti.static(walls) and (x < 0.0 or x > self.tank_length or z < 0.0):
                    kind = WALL
                elif ti.static(contour):
                    if z <= self.domain_top:
                        p, volume = self.phases.interpolate_water(self.world_point(x, z), plate_bottom)
                        if volume >= self.min_volume:
                            kind, value = WATER, p
            elif bar[0] <= i < bar[2] and bar[1] <= j < bar[3]:
                kind, value = BAR, (j - bar[1] + 0.5) / (bar[3] - bar[1])
            self.kind[i, j] = kind
            self.value[i, j] = value

    @ti.kernel
    def colour(self, low: float, high: float):
        """The sampled pixels' colours; water through the colormap from `low` to `high`."""
        for i, j in self.image:
            kind = self.kind[i, j]
            c = ti.Vector(self.background, dt=ti.f32)
            if kind == WALL:
                c = ti.Vector(self.wall, dt=ti.f32)
            elif kind == BAR:
                c = self.cmap.colour(self.value[i, j])
            elif kind == WATER:
                c = self.cmap.colour((self.value[i, j] - low) / (high - low))
            self.image[i, j] = c

    @ti.kernel
    def place_dots(self, quantity: ti.template()):
        """Canvas positions and values of the fluid particles; retired ones and those outside
        the plot area go off-canvas (GGUI does not clip circles to the plot area) with a NaN
        value, so they take no part in the frame's colour range."""
        plot, lo, scale, size, bounds = ti.static(self.plot, self.world_lo, self.scale, self.size,
                                                  self.world_bounds)
        for k in range(self.n_fluid):
            x = self.particles.position[k]
            z = x[self.dim - 1]
            u = ti.Vector([-1.0, -1.0], dt=ti.f32)
            value = ti.math.nan
            if self.particles.tag[k] == FLUID and bounds[0] <= x[0] <= bounds[1] and bounds[2] <= z <= bounds[3]:
                u[0] = (plot[0] + (x[0] - lo[0]) * scale) / size[0]
                u[1] = (plot[1] + (z - lo[1]) * scale) / size[1]
                if ti.static(quantity == QUANTITY_CODE["speed"]):
                    value = self.particles.velocity[k].norm()
                elif ti.static(quantity == QUANTITY_CODE["height"]):
                    value = z - self.surface
                else:
                    value = self.phases.particle_pressure(k, self.particles.density[k])
            self.dots[k] = u
            self.dot_values[k] = value

    @ti.kernel
    def colour_dots(self, low: float, high: float):
        for k in range(self.n_fluid):
            value = self.dot_values[k]
            if value != value:  # NaN: an off-canvas dot; any colour will do, but its index must be valid
                value = low
            self.dot_colours[k] = self.cmap.shader_colour((value - low) / (high - low))

    # -- host side ------------------------------------------------------------------------------
    def backdrop(self, canvas) -> None:
        """Background and colour bar only (behind a 3D camera view)."""
        self.sample(0.0, False, False)
        self.colour(0.0, 1.0)
        canvas.set_image(self.image)

    def plate_triangles(self, plate_bottom: float) -> np.ndarray:
        """(6, 2) canvas coordinates of the plate's section: two triangles, at least 2 px thick."""
        s = self.sim.scene
        cx, half_w, half_t = s.plate_centre[0], s.plate_half_size[0], s.plate_half_size[-1]
        (x0, z0), (x1, z1) = (self.layout.pixel(cx - half_w, plate_bottom),
                              self.layout.pixel(cx + half_w, plate_bottom + 2 * half_t))
        if z1 - z0 < MIN_PLATE_PX:
            mid = (z0 + z1) / 2
            z0, z1 = mid - MIN_PLATE_PX / 2, mid + MIN_PLATE_PX / 2
        corners = np.array([[x0, z0], [x1, z0], [x1, z1], [x0, z0], [x1, z1], [x0, z1]], dtype=np.float32)
        return corners / np.array([self.layout.width, self.layout.height], dtype=np.float32)

    def water_values(self) -> np.ndarray:
        """The pressures (Pa) of the water pixels that the last contour `sample` found."""
        return self.value.to_numpy()[self.kind.to_numpy() == WATER]

    def draw(self, canvas, mode: str, colour_by: str, scale) -> tuple[float, float]:
        """Issue this frame's GGUI calls for the simulation's current state, coloured over the
        range that `scale` (ranges.py) chooses from the values shown; returns that range."""
        plate_bottom = self.sim.plate_motion(self.sim.time)[0]
        if mode == "contour":
            self.sim.prepare_sorted()  # the grid and sorted arrays of the state being drawn
            self.sample(plate_bottom, True, True)
            low, high = scale.choose(self.water_values() if scale.needs_values else None)
            self.colour(low, high)
            canvas.set_image(self.image)
        else:
            self.sample(plate_bottom, False, True)
            self.colour(0.0, 1.0)
            canvas.set_image(self.image)
            self.place_dots(QUANTITY_CODE[colour_by])
            low, high = scale.choose(self.dot_values.to_numpy() if scale.needs_values else None)
            self.colour_dots(low, high)
            canvas.circles(self.dots, radius=self.dot_radius, per_vertex_color=self.dot_colours)
        if self.has_plate:
            self.plate_vertices.from_numpy(self.plate_triangles(plate_bottom))
            canvas.triangles(self.plate_vertices, color=colours.for_shader(colours.PLATE))
        return low, high
