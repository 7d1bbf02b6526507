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

With resolution.symmetry (docs/physics.md §8.7) the low face of each axis named is a mirror
plane through the plate's centre instead of the wall at 0, and only the tank on its high side
is computed. The plane's mirror is the tank's (Eq. 8.1: position mirrored, normal velocity
negated, density and mass copied), so the tank's masks give every image, edge and corner
included, but a ghost mirrored in planes only (SYMMETRY_GHOST) is the fluid twin it stands
for, not a wall; one mirrored in a plane and a wall is the twin's wall ghost (TANK_GHOST).
The twin's plate ghosts are composite kinds: the source mirrored in a subset of the planes,
then in a plate face (composite_kind). Contact reflects at a plane without failing: a
particle through it swaps places with its twin.
"""


import taichi as ti

from taichi_sph.sph.particles import FLUID, PARKED, PLATE_GHOST, SYMMETRY_GHOST, TANK_GHOST, key_stride


@ti.data_oriented
class Boundaries:
    def __init__(self, scene, particles):
        self.p = particles
        self.dim = scene.dim
        self.support = 2.0 * scene.h
        self.walls = tuple(scene.tank_extent)  # high walls of the horizontal axes
        # resolution.symmetry: the axes whose low face is a mirror plane (at lows[a], the plate's
        # centre) instead of the wall at 0
        self.symmetry = tuple(scene.symmetry_axes)
        self.symmetric = bool(self.symmetry)
        self.lows = tuple(scene.domain_low)
        self.key_stride = key_stride(scene.dim, len(self.symmetry))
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
            if ti.static(a in self.symmetry):
                if x[a] < self.lows[a]:  # through a mirror plane: it swaps places with its twin
                    x[a] = 2.0 * self.lows[a] - x[a]
                    u[a] = -u[a]
            else:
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
                        self.emit(i, self.mask_tag(mask, x), mask)
                if ti.static(self.has_plate):
                    for face in ti.static(range(2 * self.dim)):
                        if self.facing_plate(face, x, lo, hi, margin):
                            self.emit(i, PLATE_GHOST + face, 2 ** self.dim + face)
                if ti.static(self.has_plate and self.symmetric):  # the twins' plate ghosts
                    for sub in ti.static(range(1, 2 ** len(self.symmetry))):
                        if self.near_planes(sub, x, self.support + margin):
                            twin, _ = self.twin(sub, x, x)
                            for face in ti.static(self.composite_faces(sub)):
                                if self.facing_plate(face, twin, lo, hi, margin):
                                    self.emit(i, PLATE_GHOST + face, ti.static(self.composite_kind(sub, face)))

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
            if ti.static(self.has_plate and self.symmetric):
                for sub in ti.static(range(1, 2 ** len(self.symmetry))):
                    for face in ti.static(self.composite_faces(sub)):
                        if kind == ti.static(self.composite_kind(sub, face)):  # Eq. 8.7: the twin's plate ghost
                            twin, twin_u = self.twin(sub, x, u)
                            wanted = self.near_planes(sub, x, self.support) and self.facing_plate(face, twin, lo,
                                                                                                   hi, 0.0)
                            g, v = self.plate_image(face, twin, twin_u, lo, hi, plate_speed)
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
            if ti.static(a in self.symmetry):  # the low face is the mirror plane
                if x[a] - self.lows[a] < reach or self.walls[a] - x[a] < reach:
                    near[a] = 1
                wall[a] = self.lows[a]
                if not self.on_plane_side(x, a):
                    wall[a] = self.walls[a]
            else:
                if x[a] < reach:
                    near[a] = 1
                if ti.static(a < self.dim - 1):
                    if self.walls[a] - x[a] < reach:
                        near[a] = 1
                    if x[a] > 0.5 * self.walls[a]:
                        wall[a] = self.walls[a]
        return near, wall

    # -- symmetry planes (resolution.symmetry) ------------------------------------------------
    @ti.func
    def on_plane_side(self, x, a: ti.template()):
        """Is x nearer axis a's mirror plane than the wall opposite it (so mirrored in the plane)?"""
        return x[a] <= 0.5 * (self.lows[a] + self.walls[a])

    @ti.func
    def mask_tag(self, mask: ti.template(), x):
        """The tag of x's tank ghost of `mask`: SYMMETRY_GHOST when every face of the mask is a
        mirror plane (the ghost is a fluid twin), else TANK_GHOST (a wall's ghost, maybe a twin's)."""
        tag = TANK_GHOST
        if ti.static(self.planes_only(mask)):
            image = True
            for a in ti.static(self.symmetry):
                if ti.static((mask >> a) & 1):
                    if not self.on_plane_side(x, a):
                        image = False
            if image:
                tag = SYMMETRY_GHOST
        return tag

    def planes_only(self, mask: int) -> bool:
        """Are all the faces of tank mask `mask` (one bit per axis) on axes with a mirror plane?"""
        return self.symmetric and all(a in self.symmetry for a in range(self.dim) if (mask >> a) & 1)

    def plane_axes(self, sub: int) -> tuple[int, ...]:
        """The axes of the planes in subset `sub` (bit b: the plane of axis symmetry[b])."""
        return tuple(a for b, a in enumerate(self.symmetry) if (sub >> b) & 1)

    def composite_faces(self, sub: int) -> tuple[int, ...]:
        """The plate faces whose ghosts of a twin across the planes of `sub` a computed particle
        can see: those along the other axes (the twin of a particle facing a face across a
        plane faces the opposite face, whose ghosts are seen only from the side not computed)."""
        return tuple(f for f in range(2 * self.dim) if f // 2 not in self.plane_axes(sub))

    def composite_kind(self, sub: int, face: int) -> int:
        """The kind of a ghost of plate face `face` of the twin across the planes of `sub`."""
        return 2 ** self.dim + 2 * self.dim * sub + face

    @ti.func
    def near_planes(self, sub: ti.template(), x, reach):
        """Is x within `reach` of every plane of subset `sub`?"""
        near = True
        for a in ti.static(self.plane_axes(sub)):
            if x[a] - self.lows[a] >= reach:
                near = False
        return near

    @ti.func
    def twin(self, sub: ti.template(), x, u):
        """The twin of a particle at x moving at u across the planes of subset `sub`: x mirrored
        in each plane, its normal velocity negated (Eq. 8.5)."""
        for a in ti.static(self.plane_axes(sub)):
            x[a] = 2.0 * self.lows[a] - x[a]
            u[a] = -u[a]
        return x, u

    @ti.func
    def plate_image(self, face: ti.template(), x, u, lo, hi, plate_speed):
        """A particle at x moving at u mirrored in plate face `face` (Eq. 8.2, 8.3)."""
        a = ti.static(face // 2)
        plane = lo[a] if ti.static(face % 2 == 0) else hi[a]
        wall_velocity = -plate_speed if ti.static(a == self.dim - 1) else 0.0
        x[a] = 2.0 * plane - x[a]
        if ti.static(self.mirror_plate_velocity):
            u[a] = 2.0 * wall_velocity - u[a]
        else:
            u[a] = wall_velocity
        return x, u

    @ti.func
    def source_twin(self, slot, source):
        """(x, u) of the fluid particle ghost `slot` mirrors in a wall or the plate: its source,
        or for an image across planes (a tank mask's plane faces, a composite kind) the
        source's twin there, from which the wall's Riemann problem is solved (Eq. 8.6, 8.8)."""
        x = self.p.position[source]
        u = self.p.velocity[source]
        kind = self.p.key[slot] - source * self.key_stride
        planes = 0  # bit b: mirrored in the plane of axis symmetry[b]
        if kind < 2 ** self.dim:
            for b in ti.static(range(len(self.symmetry))):
                if (kind >> self.symmetry[b]) & 1 and self.on_plane_side(x, self.symmetry[b]):
                    planes |= 1 << b
        else:
            planes = (kind - 2 ** self.dim) // (2 * self.dim)
        for b in ti.static(range(len(self.symmetry))):
            a = ti.static(self.symmetry[b])
            if (planes >> b) & 1:
                x[a] = 2.0 * self.lows[a] - x[a]
                u[a] = -u[a]
        return x, u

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
