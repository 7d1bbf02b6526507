"""Mirror (ghost) particles at the tank and on every face of the moving plate.

Randles & Libersky (1996) mirror boundaries, as the seed uses them (its Fig. 4;
docs/physics.md §8):

* every fluid particle within 2h of a solid face, and inside that face's extent, gets a
  ghost mirrored in the face's plane: position 2 x_wall - x_i, normal velocity
  2 V_wall,n - u_i,n, tangential velocity u_i,t (free slip), and the density and mass of i;
* as an option (boundary.plate_ghost_velocity = "plate") a plate ghost's normal velocity is
  the plate's own, V_plate,n, as Adami, Hu & Adams (2012) take the wall velocity in the
  continuity equation. The mirrored ghost of a fluid particle at rest under a plate that
  starts to move at V approaches it at 2V, so the first layer is compressed at twice the
  rate the plate imposes, and the impulsive contact rings (1.4-1.6x the acoustic pressure,
  period about 8 dx/c0); with the plate's velocity it hardly rings, but the pressure rises
  over a few dx/c0 instead of one or two. The tank's faces, which do not start impulsively,
  keep the mirror (with their zero velocity the plateau under a piston sank by 7 %);
* with the plate's velocity, as a further option (boundary.plate_ghost_pressure = "riemann",
  fluid.FluidModel.riemann_ghost_pressure) a plate ghost's pressure is 2 p* - p_i, p* the wall
  pressure of the acoustic Riemann problem between its source and the plate, so the contact
  reads rho0 c0 V at once instead of rising over a few dx/c0;
* near a tank corner a particle also gets the ghost mirrored in both (in 3D, all three)
  faces: one ghost for every non-empty subset of the faces it is near;
* the ghost set is chosen when the neighbour lists are built and each ghost follows its
  source every step; a ghost whose source has left its face's reach is parked (inactive);
* nothing interacts across the plate: a ghost of plate face f is seen only from the fluid
  side of f, and any other pair is cut when the segment between the two crosses the plate.

The tank is open at the top: walls at x = 0, length (and y = 0, width in 3D), floor at z = 0.
"""


import taichi as ti

from taichi_sph.sph.particles import FLUID, PARKED, PLATE_GHOST, TANK_GHOST, key_stride


@ti.data_oriented
class Boundaries:
    def __init__(self, scene, particles):
        self.p = particles
        self.dim = scene.dim
        self.support = 2.0 * scene.h
        self.walls = tuple(scene.tank_extent)  # high walls of the horizontal axes
        self.key_stride = key_stride(scene.dim)
        self.has_plate = scene.plate is not None
        self.hydrostatic_ghosts = scene.boundary.ghost_pressure == "hydrostatic"
        self.mirror_plate_velocity = scene.boundary.plate_ghost_velocity == "mirror"
        self.reflect_depth = 0.5 * scene.resolution.dx  # deepest crossing repaired by reflection
        # how far inside a face a particle may have started a step and still count as having
        # come in through it: the face's height is rounded to f32 (1e-3 h is far above that,
        # as the probes' offset, and far below a plate's mid-plane)
        self.face_slack = 1e-3 * scene.h
        if self.has_plate:
            self.plate_centre = tuple(scene.plate_centre)
            self.plate_half = tuple(scene.plate_half_size)
        else:
            self.plate_centre = (0.0,) * (self.dim - 1)
            self.plate_half = (0.0,) * self.dim

    # -- geometry -------------------------------------------------------------------------
    @ti.func
    def plate_box(self, plate_bottom):
        """Lower and upper corners of the plate at the current bottom height."""
        lo = ti.Vector.zero(self.p.real, self.dim)
        hi = ti.Vector.zero(self.p.real, self.dim)
        for a in ti.static(range(self.dim - 1)):
            lo[a] = self.plate_centre[a] - self.plate_half[a]
            hi[a] = self.plate_centre[a] + self.plate_half[a]
        lo[self.dim - 1] = plate_bottom
        hi[self.dim - 1] = plate_bottom + 2.0 * self.plate_half[self.dim - 1]
        return lo, hi

    @ti.func
    def segment_hits_box(self, a, b, lo, hi):
        """True when the open segment a-b passes through the interior of the box (slab test)."""
        t0 = 0.0
        t1 = 1.0
        hit = True
        for k in ti.static(range(self.dim)):
            if hit:
                if (a[k] <= lo[k] and b[k] <= lo[k]) or (a[k] >= hi[k] and b[k] >= hi[k]):
                    hit = False
                else:
                    d = b[k] - a[k]
                    if d != 0.0:
                        ta = (lo[k] - a[k]) / d
                        tb = (hi[k] - a[k]) / d
                        t0 = ti.max(t0, ti.min(ta, tb))
                        t1 = ti.min(t1, ti.max(ta, tb))
                        if t0 >= t1:
                            hit = False
        return hit

    @ti.func
    def near_plate(self, x, lo, hi):
        """Within a kernel support of the plate box? Farther points cannot see across it."""
        d2 = 0.0
        for a in ti.static(range(self.dim)):
            gap = ti.max(ti.max(lo[a] - x[a], x[a] - hi[a]), 0.0)
            d2 += gap * gap
        return d2 < self.support * self.support

    @ti.func
    def visible_from(self, xi, near, xj, tag_j, lo, hi):
        """`visible` for a point whose near_plate(xi) is `near`. From farther than 2h no segment
        shorter than 2h reaches the plate, and a plate ghost within 2h lies across it, so only
        the tag needs checking there."""
        ok = tag_j < PLATE_GHOST
        if near:
            ok = self.visible(xi, xj, tag_j, lo, hi)
        return ok

    @ti.func
    def visible(self, xi, xj, tag_j, lo, hi):
        """May a point at xi (fluid side) interact with particle j? Only called when there is a plate."""
        ok = True
        if tag_j >= PLATE_GHOST:
            face = tag_j - PLATE_GHOST
            for f in ti.static(range(2 * self.dim)):
                if face == f:
                    if ti.static(f % 2 == 0):
                        ok = xi[f // 2] < lo[f // 2]
                    else:
                        ok = xi[f // 2] > hi[f // 2]
        else:
            ok = not self.segment_hits_box(xi, xj, lo, hi)
        return ok

    @ti.func
    def inside_plate(self, x, lo, hi):
        inside = True
        for a in ti.static(range(self.dim)):
            if x[a] <= lo[a] or x[a] >= hi[a]:
                inside = False
        return inside

    # -- contact ----------------------------------------------------------------------------
    @ti.func
    def keep_out_of_tank_walls(self, x, u):
        """Reflect a particle that has just crossed the floor or a wall by at most
        `reflect_depth` (a particle on the wall coincides with its own ghost and feels no
        push, so it can drift a hair past it); deeper crossings are failures.

        Returns (x, u, crossed_too_far)."""
        too_far = False
        for a in ti.static(range(self.dim)):
            if x[a] < 0.0:
                if -x[a] > self.reflect_depth:
                    too_far = True
                x[a] = -x[a]
                u[a] = -u[a]
            if ti.static(a < self.dim - 1):
                if x[a] > self.walls[a]:
                    if x[a] - self.walls[a] > self.reflect_depth:
                        too_far = True
                    x[a] = 2.0 * self.walls[a] - x[a]
                    u[a] = -u[a]
        return x, u, too_far

    @ti.func
    def keep_out_of_plate(self, x_old, x, u, lo_old, hi_old, lo, hi, plate_speed):
        """Reflect a particle a hair inside the plate back out through the face it came in by,
        with the face's velocity; returns (x, u, entered_too_far). x_old and the box
        lo_old, hi_old: before the step; x and lo, hi: after it.

        The face is the one the particle was outside of before the step, not the nearest one:
        in a plate thinner than the kernel support a particle past the mid-plane is nearer the
        far face, and pushing it out there would let water through the plate. A particle
        already inside before the step (deeper than `face_slack`) is a failure."""
        too_far = False
        if self.inside_plate(x, lo, hi):
            nearest = self.reflect_depth * 2.0 + 1.0
            face = -1
            for f in ti.static(range(2 * self.dim)):
                a = ti.static(f // 2)
                depth = x[a] - lo[a] if ti.static(f % 2 == 0) else hi[a] - x[a]
                came_in = False
                if ti.static(f % 2 == 0):
                    came_in = x_old[a] <= lo_old[a] + self.face_slack
                else:
                    came_in = x_old[a] >= hi_old[a] - self.face_slack
                if came_in and depth < nearest:
                    nearest = depth
                    face = f
            if face < 0 or nearest > self.reflect_depth:
                too_far = True
            for f in ti.static(range(2 * self.dim)):
                if face == f:
                    a = ti.static(f // 2)
                    plane = lo[a] if ti.static(f % 2 == 0) else hi[a]
                    wall_velocity = -plate_speed if ti.static(a == self.dim - 1) else 0.0
                    x[a] = 2.0 * plane - x[a]
                    u[a] = 2.0 * wall_velocity - u[a]
        return x, u, too_far

    # -- ghosts -----------------------------------------------------------------------------
    # A ghost is a function of its source's state and its kind (a tank mirror mask, or a
    # plate face): `make_ghosts` picks the kinds each source needs when the neighbour lists
    # are built, with a margin for the motion until the next build; `refresh_ghosts` moves
    # every ghost with its source each step and parks the ghosts the exact rule above does
    # not want now (the source is farther than 2h from the face, or outside its extent).
    @ti.func
    def emit(self, source, tag, kind):
        k = ti.atomic_add(self.p.ghost_count[None], 1)
        if k < self.p.ghost_capacity:
            slot = self.p.n_fluid + k
            self.p.tag[slot] = tag
            self.p.source[slot] = source
            self.p.key[slot] = source * self.key_stride + kind

    @ti.func
    def make_ghosts(self, plate_bottom, margin):
        """Choose the ghost slots for the current fluid state: every kind a source may need
        while it and the plate move less than `margin` (positions follow in refresh_ghosts)."""
        ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
        for _ in range(1):
            self.p.ghost_count[None] = 0
        lo, hi = self.plate_box(plate_bottom)
        for i in range(self.p.n_fluid):
            if self.p.tag[i] == FLUID:
                x = self.p.position[i]
                near, _ = self.tank_faces_near(x, self.support + margin)
                for mask in ti.static(range(1, 2 ** self.dim)):
                    if self.mask_near(mask, near):
                        self.emit(i, TANK_GHOST, mask)
                if ti.static(self.has_plate):
                    for face in ti.static(range(2 * self.dim)):
                        if self.facing_plate(face, x, lo, hi, margin):
                            self.emit(i, PLATE_GHOST + face, 2 ** self.dim + face)

    @ti.func
    def refresh_ghosts(self, plate_bottom, plate_speed, park: ti.template()):
        """Mirror every ghost's source in its face(s) now (plate_speed is downward, m/s); with
        `park`, put the ghosts not wanted now at PARKED (the list build lists them all at
        their mirror positions: they may be wanted before the next build)."""
        lo, hi = self.plate_box(plate_bottom)
        ti.loop_config(serialize=True)  # a few thousand mirror images: cheaper than waking the thread pool
        for k in range(ti.min(self.p.ghost_count[None], self.p.ghost_capacity)):
            slot = self.p.n_fluid + k
            i = self.p.source[slot]
            kind = self.p.key[slot] - i * self.key_stride
            x = self.p.position[i]
            u = self.p.velocity[i]
            g = x
            v = u
            wanted = True
            near, wall = self.tank_faces_near(x, self.support)
            for mask in ti.static(range(1, 2 ** self.dim)):
                if kind == mask:
                    wanted = self.mask_near(mask, near)
                    for a in ti.static(range(self.dim)):
                        if ti.static((mask >> a) & 1):
                            g[a] = 2.0 * wall[a] - x[a]  # Eq. 8.1: mirrored, free slip
                            v[a] = -u[a]
            if ti.static(self.has_plate):
                for face in ti.static(range(2 * self.dim)):
                    if kind == 2 ** self.dim + face:
                        wanted = self.facing_plate(face, x, lo, hi, 0.0)
                        a = ti.static(face // 2)
                        plane = lo[a] if ti.static(face % 2 == 0) else hi[a]
                        wall_velocity = -plate_speed if ti.static(a == self.dim - 1) else 0.0
                        g[a] = 2.0 * plane - x[a]
                        if ti.static(self.mirror_plate_velocity):
                            v[a] = 2.0 * wall_velocity - u[a]  # Eq. 8.2 (the seed)
                        else:
                            v[a] = wall_velocity  # Eq. 8.3 (plate_ghost_velocity = "plate")
            if ti.static(park):
                if not wanted:
                    g = ti.Vector.zero(self.p.real, self.dim) + PARKED
            self.p.position[slot] = g
            self.p.velocity[slot] = v

    @ti.func
    def tank_faces_near(self, x, reach):
        """Per axis: 1 when x is within `reach` of the axis' low or high face, and the
        coordinate of the nearer face, in which x's ghosts mirror (the floor has no lid)."""
        near = ti.Vector.zero(ti.i32, self.dim)
        wall = ti.Vector.zero(self.p.real, self.dim)
        for a in ti.static(range(self.dim)):
            if x[a] < reach:
                near[a] = 1
            if ti.static(a < self.dim - 1):
                if self.walls[a] - x[a] < reach:
                    near[a] = 1
                if x[a] > 0.5 * self.walls[a]:
                    wall[a] = self.walls[a]
        return near, wall

    @ti.func
    def mask_near(self, mask: ti.template(), near):
        """Is x near every face in `mask` (one bit per axis)?"""
        wanted = True
        for a in ti.static(range(self.dim)):
            if ti.static((mask >> a) & 1):
                if near[a] == 0:
                    wanted = False
        return wanted

    @ti.func
    def facing_plate(self, face: ti.template(), x, lo, hi, margin):
        """Is x on the fluid side of plate face `face`, within 2h of it and inside its
        extent, all widened by `margin`?"""
        a = ti.static(face // 2)
        plane = lo[a] if ti.static(face % 2 == 0) else hi[a]
        distance = plane - x[a] if ti.static(face % 2 == 0) else x[a] - plane
        within = distance > -margin and distance < self.support + margin
        for b in ti.static(range(self.dim)):
            if ti.static(b != a):
                if x[b] < lo[b] - margin or x[b] > hi[b] + margin:
                    within = False
        return within
