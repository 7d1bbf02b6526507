"""A plain WCSPH loop, the yardstick that `taichi-sph bench --yardstick` measures the solver against.

The solver's speed on one machine says little about the next: CPUs differ, and so does what
else their host runs. This loop runs in the same process as the benchmark, alternating with
it block by block, so the ratio of the two is a figure that compares across machines. It is
the loop anyone would write first, in the style of Taichi's examples/simulation/pbf2d.py:

    every step, one kernel:   cell search (particles binned into cells of 2h)
                              -> density rate and acceleration, each pair seen from both sides
                              -> explicit Euler, particles kept inside the tank's box

with the solver's kernel (Wendland C2), equation of state (Tait) and lattice, and nothing of
what makes the solver faster or more faithful: no neighbour lists, no ghosts (the box clamps
the particles instead), no sorting, no striped schedule, no plate, no viscosity, no filter.
Its loop and arithmetic are its own (only the initial densities come from taichi_sph.sph),
so a change to the solver's physics or its loops leaves the yardstick where it was.
"""

import math

import numpy as np
import taichi as ti

CELL_CAPACITY = 48  # particles a cell of 2h holds (about 7 at rest in 2D, h = 1.3 dx)


@ti.func
def wendland_c2_f(q, a_d, h):
    """Wendland C2's F(q) with grad_i W_ij = F(q) x_ij: F = -5 a_d (1 - q/2)^3 / h^2 (Wendland 1995)."""
    t = 1.0 - 0.5 * q
    return -5.0 * a_d * t * t * t / (h * h)


@ti.func
def tait(rho, rho0, b, gamma: ti.template()):
    """p = B ((rho / rho0)^gamma - 1), B = c0^2 rho0 / gamma (Tait)."""
    return b * ((rho / rho0) ** gamma - 1.0)


@ti.data_oriented
class Yardstick:
    """n particles at `positions` (n, dim) with `densities`, in the box [0, upper] of the tank."""

    def __init__(self, positions: np.ndarray, densities: np.ndarray, *, h: float, mass: float, rho0: float,
                 c0: float, gamma: int, gravity: float, upper: tuple[float, ...], dt: float):
        n, dim = positions.shape
        self.n, self.dim = n, dim
        self.h, self.mass, self.rho0, self.gamma, self.dt = h, mass, rho0, int(gamma), dt
        self.b = c0 * c0 * rho0 / gamma
        self.a_d = 7.0 / (4.0 * math.pi * h * h) if dim == 2 else 21.0 / (16.0 * math.pi * h ** 3)
        self.gravity = gravity
        self.cell = 2.0 * h
        self.upper = tuple(upper)
        self.cells = tuple(int(math.ceil(u / self.cell)) + 1 for u in self.upper)
        self.x = ti.Vector.field(dim, ti.f32, n)
        self.v = ti.Vector.field(dim, ti.f32, n)
        self.rho = ti.field(ti.f32, n)
        self.a = ti.Vector.field(dim, ti.f32, n)
        self.drho = ti.field(ti.f32, n)
        self.cell_count = ti.field(ti.i32, self.cells)
        self.cell_members = ti.field(ti.i32, self.cells + (CELL_CAPACITY,))
        self.x.from_numpy(positions.astype(np.float32))
        self.rho.from_numpy(densities.astype(np.float32))
        self.v.fill(0.0)

    @ti.func
    def cell_of(self, x):
        return ti.cast(ti.floor(x / self.cell), ti.i32)

    @ti.func
    def rates_of(self, i):
        """Continuity dρ_i/dt = Σ m u_ij·∇W and momentum du_i/dt = -Σ m (p_i/ρ_i² + p_j/ρ_j²) ∇W + g."""
        xi, vi, rhoi = self.x[i], self.v[i], self.rho[i]
        pi = tait(rhoi, self.rho0, self.b, self.gamma) / (rhoi * rhoi)
        drho = 0.0
        acc = ti.Vector.zero(ti.f32, self.dim)
        acc[self.dim - 1] = -self.gravity
        home = self.cell_of(xi)
        for offset in ti.static(ti.grouped(ti.ndrange(*((-1, 2),) * self.dim))):
            c = home + offset
            inside = True
            for d in ti.static(range(self.dim)):
                inside = inside and 0 <= c[d] < self.cells[d]
            if inside:
                for k in range(self.cell_count[c]):
                    j = self.cell_members[c, k]
                    x_ij = xi - self.x[j]
                    q = x_ij.norm() / self.h
                    if j != i and q < 2.0:
                        grad = wendland_c2_f(q, self.a_d, self.h) * x_ij
                        rhoj = self.rho[j]
                        pj = tait(rhoj, self.rho0, self.b, self.gamma) / (rhoj * rhoj)
                        drho += self.mass * (vi - self.v[j]).dot(grad)
                        acc -= self.mass * (pi + pj) * grad
        return drho, acc

    @ti.kernel
    def step(self):
        """One step: the cell search, the rates, then Euler with the box's walls."""
        for c in ti.grouped(self.cell_count):
            self.cell_count[c] = 0
        for i in range(self.n):
            c = self.cell_of(self.x[i])
            k = ti.atomic_add(self.cell_count[c], 1)
            if k < CELL_CAPACITY:
                self.cell_members[c, k] = i
            else:
                ti.atomic_sub(self.cell_count[c], 1)
        for i in range(self.n):
            self.drho[i], self.a[i] = self.rates_of(i)
        for i in range(self.n):
            v = self.v[i] + self.dt * self.a[i]
            x = self.x[i] + self.dt * v
            for d in ti.static(range(self.dim)):
                if x[d] < 0.0 or x[d] > self.upper[d]:
                    x[d] = ti.min(ti.max(x[d], 0.0), self.upper[d])
                    v[d] = 0.0
            self.x[i], self.v[i] = x, v
            self.rho[i] += self.dt * self.drho[i]

    def finite(self) -> bool:
        return bool(np.isfinite(self.rho.to_numpy()).all() and np.isfinite(self.x.to_numpy()).all())


def for_scene(scene) -> Yardstick:
    """The yardstick on `scene`'s lattice and densities at its dx, h, c0 and acoustic time step."""
    from taichi_sph.sph import eos

    positions = scene.fluid_lattice()
    f = scene.fluid
    upper = tuple(scene.tank_extent) + (scene.tank.height,)
    return Yardstick(positions, eos.hydrostatic_density(scene, positions[:, -1]), h=scene.h,
                     mass=scene.particle_mass, rho0=f.rho0, c0=scene.c0, gamma=f.gamma, gravity=f.gravity,
                     upper=upper, dt=scene.acoustic_dt)
