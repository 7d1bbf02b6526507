"""Particle storage: Taichi fields, sized once.

Two orders live side by side:

* the *slot* order: fluid particles in slots [0, n_fluid), ghosts in slots
  [n_fluid, n_fluid + n_ghost), chosen at each neighbour-list build and moved with their
  sources every step. Fluid state (position, velocity, density) persists here.
* the *sorted* order, fixed by the neighbour grid at each list build: every particle's
  attributes gathered cell by cell each step (suffix `_s`), so the pair loop reads
  neighbours that sit together in memory. Pressure exists only in this order: it is a
  function of density (Tait), so it is computed once per step at the gather and never
  stored in slot order. Ghosts not wanted until the next build sit at PARKED. With
  `packed` (the CPU backend) a slot's sorted attributes form one record, so a pair reads
  its neighbour from one cache line (2-3 % off the step, docs/performance.md); without it
  (GPU backends) each attribute is an array of its own, which a warp reads coalesced.

Tags say what a slot holds: fluid, a retired fluid particle (left the domain), a ghost of
the tank, a ghost of plate face f (PLATE_GHOST + f, faces numbered 2*axis + side), or, with
resolution.symmetry, a symmetry image: a fluid particle's mirror in a symmetry plane, which
stands for its twin on the side not computed and counts as fluid in every pair rule (its own
negative tag, so that no wall test, `tag == TANK_GHOST` or `tag >= PLATE_GHOST`, takes it).
A ghost's `source` is the fluid particle it mirrors; a fluid particle's source is itself.
The within-cell ordering key, source * key_stride + ghost kind, is the same from run to run.
"""


import taichi as ti

FLUID = 0
RETIRED = -1
TANK_GHOST = 1
PLATE_GHOST = 2
SYMMETRY_GHOST = -2
PARKED = 1.0e6  # m: a ghost parked here (not wanted now) fails every distance test


def key_stride(dim: int, planes: int = 0) -> int:
    """Room for every ghost kind of one source: tank mirror masks 1..2^d-1, then plate faces,
    then (with `planes` symmetry planes) the plate faces of each non-empty subset of the planes'
    images (boundary.Boundaries.composite_kind)."""
    return 2 ** dim + 2 * dim * 2 ** planes


@ti.data_oriented
class Particles:
    def __init__(self, dim: int, n_fluid: int, ghost_capacity: int, real, packed: bool = False):
        self.dim = dim
        self.n_fluid = n_fluid
        self.ghost_capacity = ghost_capacity
        self.capacity = n_fluid + ghost_capacity
        self.real = real
        vec = ti.types.vector(dim, real)
        cap = self.capacity

        # slot order
        self.position = vec.field(shape=cap)
        self.velocity = vec.field(shape=cap)
        self.tag = ti.field(ti.i32, cap)
        self.source = ti.field(ti.i32, cap)
        self.key = ti.field(ti.i32, cap)
        # fluid only
        self.density = ti.field(real, n_fluid)
        self.density_rate = ti.field(real, n_fluid)
        self.acceleration = vec.field(shape=n_fluid)
        # sorted order
        self.position_s = vec.field()
        self.velocity_s = vec.field()
        self.inv_density_s = ti.field(real)  # the pair loops multiply: no division per pair
        self.pressure_s = ti.field(real)
        self.density_s = ti.field(real)
        self.tag_s = ti.field(ti.i32)
        sorted_fields = (self.position_s, self.velocity_s, self.inv_density_s, self.pressure_s, self.density_s,
                         self.tag_s)
        if packed:  # one record per slot (32 bytes in 2D, f32): a neighbour is one cache line
            ti.root.dense(ti.i, cap).place(*sorted_fields)
        else:  # one array per attribute: a GPU warp's neighbouring slots read neighbouring words
            for f in sorted_fields:
                ti.root.dense(ti.i, cap).place(f)

        self.ghost_count = ti.field(ti.i32, ())  # may exceed ghost_capacity: then the step is refused
        self.retired_count = ti.field(ti.i32, ())

    def bytes_per_slot(self) -> int:
        f = 4 if self.real == ti.f32 else 8
        d = self.dim
        slot = f * (2 * d) + 3 * 4 + f * (2 * d + 3) + 4  # slot + sorted arrays
        return slot

    def memory_bytes(self) -> int:
        f = 4 if self.real == ti.f32 else 8
        return self.capacity * self.bytes_per_slot() + self.n_fluid * f * (2 + self.dim)

    @ti.func
    def n_total(self):
        return self.n_fluid + ti.min(self.ghost_count[None], self.ghost_capacity)
