"""3D frames: the fluid particles as shaded spheres coloured by pressure or speed, seen from
above the tank or from its side (ti.ui.Scene with a perspective camera), with the plate as a
box and the tank's edges as lines.

The camera is placed so that the tank fills the layout's plot area (not the whole window),
which keeps the colour bar, painted into the backdrop image on the right, clear of the
particles. Every field is allocated once.
"""


import math

import numpy as np
import taichi as ti

from taichi_sph.render import colours
from taichi_sph.render.options import QUANTITY_CODE
from taichi_sph.sph.particles import FLUID

FOV_DEGREES = 45.0  # GGUI's default vertical field of view
MARGIN = 1.08  # world framed with 8 % to spare
PLATE_VIEW_MARGIN = 1.0  # the plate view: this many plate widths of water on each side of the plate
PARKED = -1.0e3  # retired particles are moved far below the floor, out of every view


def box_triangles(lo, hi) -> np.ndarray:
    """(36, 3) vertices of the 12 triangles of an axis-aligned box, outward winding."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    c = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=np.float32)
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (2, 3, 7, 6), (1, 2, 6, 5), (3, 0, 4, 7)]
    tri = [(a, b, c_) for q in quads for (a, b, c_) in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]
    return c[np.array(tri).ravel()]


def triangle_normals(vertices: np.ndarray) -> np.ndarray:
    """Unit normal of each triangle, repeated for its three vertices (flat shading)."""
    a, b, c = vertices[0::3], vertices[1::3], vertices[2::3]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return np.repeat(n, 3, axis=0).astype(np.float32)


def box_edges(lo, hi) -> np.ndarray:
    """(24, 3) end points of the 12 edges of an axis-aligned box."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    c = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=np.float32)
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    return c[np.array(edges).ravel()]


@ti.data_oriented
class CameraRenderer:
    def __init__(self, sim, layout, colormap):
        s = sim.scene
        if s.dim != 3:
            raise ValueError("CameraRenderer draws 3D scenes; 2D scenes use PlaneRenderer")
        self.sim = sim
        self.fluid = sim.fluid
        self.particles = sim.particles
        self.layout = layout
        self.cmap = colormap
        self.n_fluid = sim.particles.n_fluid
        self.radius = 0.5 * s.resolution.dx
        self.has_plate = s.plate is not None
        self.surface = s.water_surface  # the still surface z0, the zero of the height colouring

        self.centres = ti.Vector.field(3, ti.f32, self.n_fluid)
        self.centre_values = ti.field(ti.f32, self.n_fluid)  # pressure or speed; NaN: retired
        self.centre_colours = ti.Vector.field(3, ti.f32, self.n_fluid)
        self.plate_vertices = ti.Vector.field(3, ti.f32, 36)
        self.plate_normals = ti.Vector.field(3, ti.f32, 36)  # given, so GGUI computes none per frame
        self.plate_normals.from_numpy(triangle_normals(box_triangles((0, 0, 0), (1, 1, 1))))
        self.tank_edges = ti.Vector.field(3, ti.f32, 24)
        self.tank_edges.from_numpy(box_edges((0.0, 0.0, 0.0), (s.tank.length, s.tank.width, s.tank.height)))
        self.camera = ti.ui.Camera()
        self.camera.fov(FOV_DEGREES)

    @ti.kernel
    def place(self, quantity: ti.template(), x0: float, x1: float, y0: float, y1: float):
        """Sphere centres and values; retired particles, and those outside x0..x1, y0..y1 (the
        view's footprint), are parked out of view with a NaN value, so they take no part in the
        frame's colour range and cover nothing beyond the plot area."""
        for k in range(self.n_fluid):
            x = self.particles.position[k]
            c = ti.Vector([x[0], x[1], x[2]], dt=ti.f32)
            value = ti.math.nan
            if self.particles.tag[k] != FLUID or not (x0 <= x[0] <= x1 and y0 <= x[1] <= y1):
                c[2] = PARKED
            elif ti.static(quantity == QUANTITY_CODE["speed"]):
                value = self.particles.velocity[k].norm()
            elif ti.static(quantity == QUANTITY_CODE["height"]):
                value = x[2] - self.surface
            else:
                value = self.fluid.pressure(self.particles.density[k])
            self.centres[k] = c
            self.centre_values[k] = value

    @ti.kernel
    def colour(self, low: float, high: float):
        for k in range(self.n_fluid):
            value = self.centre_values[k]
            if value != value:  # NaN: a parked particle; any colour will do, but its index must be valid
                value = low
            self.centre_colours[k] = self.cmap.shader_colour((value - low) / (high - low))

    def footprint(self, view: str) -> tuple[float, float, float, float]:
        """x0, x1, y0, y1 of the particles `view` shows: the plate and PLATE_VIEW_MARGIN of its
        widths around it for "plate", else the whole tank."""
        s = self.sim.scene
        if view != "plate":
            return -math.inf, math.inf, -math.inf, math.inf
        (cx, cy), (hx, hy, _) = s.plate_centre, s.plate_half_size
        rx, ry = hx * (1 + 2 * PLATE_VIEW_MARGIN), hy * (1 + 2 * PLATE_VIEW_MARGIN)
        return cx - rx, cx + rx, cy - ry, cy + ry

    def aim(self, view: str) -> tuple[float, float, float]:
        """Point the camera for `view` (above | side | plate); returns the camera position."""
        s = self.sim.scene
        lay = self.layout
        length, width = s.tank.length, s.tank.width
        aspect = lay.width / lay.height
        fx, fy = lay.plot.width / lay.width, lay.plot.height / lay.height
        t = math.tan(math.radians(FOV_DEGREES) / 2)
        if view == "above":  # screen right = +x, screen up = +y, looking down
            span_right, span_up = length, width
            centre = np.array([length / 2, width / 2, s.tank.height])  # frame the rim: it is nearest
            forward, up = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
        elif view == "plate":  # from above as "above", framed on footprint("plate")
            x0, x1, y0, y1 = self.footprint(view)
            span_right, span_up = x1 - x0, y1 - y0
            centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, s.water_surface])
            forward, up = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
        else:  # side: from y < 0 towards +y; screen right = +x, screen up = +z
            span_right, span_up = length, s.tank.height
            centre = np.array([length / 2, 0.0, s.tank.height / 2])
            forward, up = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
        right = np.cross(forward, up)
        distance = MARGIN * max(span_right / (2 * t * aspect * fx), span_up / (2 * t * fy))
        half_h = distance * t
        half_w = half_h * aspect
        # shift so the tank centre lands on the plot area's centre, not the window's
        ndc_x = 2 * (lay.plot.x0 + lay.plot.width / 2) / lay.width - 1
        ndc_y = 2 * (lay.plot.y0 + lay.plot.height / 2) / lay.height - 1
        shift = -ndc_x * half_w * right - ndc_y * half_h * up
        target = centre + shift
        eye = target - distance * forward
        self.camera.position(*eye)
        self.camera.lookat(*target)
        self.camera.up(*up)
        return tuple(eye)

    def draw(self, scene, canvas, view: str, colour_by: str, scale) -> tuple[float, float]:
        """Issue this frame's 3D GGUI calls (after the caller has set the backdrop image),
        coloured over the range `scale` (ranges.py) chooses from the particles' values;
        returns that range."""
        self.place(QUANTITY_CODE[colour_by], *self.footprint(view))
        low, high = scale.choose(self.centre_values.to_numpy() if scale.needs_values else None)
        self.colour(low, high)
        eye = self.aim(view)
        scene.set_camera(self.camera)
        scene.ambient_light((0.55, 0.55, 0.55))
        scene.point_light(pos=eye, color=(0.55, 0.55, 0.55))
        scene.particles(self.centres, radius=self.radius, per_vertex_color=self.centre_colours)
        scene.lines(self.tank_edges, width=1.5, color=colours.for_shader(colours.TANK_EDGES))
        if self.has_plate:
            s = self.sim.scene
            bottom = self.sim.plate_motion(self.sim.time)[0]
            (cx, cy), (hx, hy, hz) = s.plate_centre, s.plate_half_size
            self.plate_vertices.from_numpy(box_triangles((cx - hx, cy - hy, bottom),
                                                         (cx + hx, cy + hy, bottom + 2 * hz)))
            scene.mesh(self.plate_vertices, normals=self.plate_normals, color=colours.for_shader(colours.PLATE),
                       two_sided=True)
        canvas.scene(scene)
        return low, high
