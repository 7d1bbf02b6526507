"""WCSPH fluid: Tait equation of state, continuity, momentum with Morris viscosity, the
Shepard filter and the Shepard-normalised interpolation used by probes and the renderer.

Equations (docs/physics.md §3-§6 and §10-§11, each tagged at the line that computes it; sums
over fluid and ghost neighbours j visible from i, read from the neighbour lists,
neighbours.NeighbourLists):

    p = c0^2 rho0 / gamma ((rho / rho0)^gamma - 1)                     (Tait, eos.py, Eq. 3.1)
    d rho_i / dt = sum_j m u_ij . grad_i W_ij                                         (continuity)
    d u_i / dt = g - sum_j m (p_i + p_j) / (rho_i rho_j) grad_i W_ij
                 + sum_j m (mu_i + mu_j) (x_ij . grad_i W_ij) u_ij
                         / (rho_i rho_j (r^2 + 0.01 h^2))                             (Morris et al. 1997)
    rho_i <- sum_j m W_ij / sum_j (m / rho_j) W_ij, self term included              (Shepard filter)
    p(x)  =  sum_j p_j V_j W(x - x_j) / sum_j V_j W(x - x_j),  V_j = m / rho_j        (probes)

with mu_i = rho_i nu and nu = viscosity / rho0. All particles share one mass m.

Optional, off unless a scene asks (compiled out when off):
    a cavitation floor, p >= fluid.min_pressure, applied as rho >= rho(min_pressure) after
    every update: water does not hold much tension, and in the thin edge jets continuity
    would otherwise keep lowering the density of separating particles, and Tait turn that
    into an unbounded tension that pulls them into clumps;
    Monaghan (1992) artificial viscosity, alpha = fluid.artificial_viscosity:
    d u_i / dt -= sum_j m Pi_ij grad_i W_ij,  Pi_ij = -alpha c0 mu_ij / rho_bar_ij for u_ij . x_ij < 0,
    mu_ij = h u_ij . x_ij / (r^2 + 0.01 h^2);
    delta-SPH density diffusion (Molteni & Colagrossi 2009), delta = fluid.delta_sph:
    d rho_i / dt += delta h c0 sum_j psi_ij . grad_i W_ij V_j,  psi_ij = 2 (rho_j - rho_i) x_ji / r^2,
    which with grad_i W_ij = F x_ij is 2 delta h c0 sum_j (rho_j - rho_i) (-F) V_j: density
    diffuses towards the neighbours' (-F > 0). This plain form also diffuses the hydrostatic
    gradient (Antuono et al. 2012 correct that); over an impact's milliseconds it does not matter.
    the plate's ghosts' pressure from the wall's acoustic Riemann problem
    (boundary.plate_ghost_pressure = "riemann"; the linear acoustic solution, as in the pairs
    of Zhang, Hu & Adams's 2017 Riemann-solver SPH but without their dissipation limiter):
    p_ghost = 2 p* - p_i,  p* = max(p_i + rho_i c0 (v_ghost - u_i) . e, min_pressure),
    e the unit vector from the ghost to its source i; the ghost carries the plate's normal
    velocity, so (v_ghost - u_i) . e is the speed at which the plate closes on i.
Both rates come from one sweep over the neighbours: they depend only on state n (Euler).

Two schedules of that sweep, and of the Shepard filter's, give the same sums (to rounding):
    full    (GPU backends) one thread per fluid particle walks its whole list and sums
            its own terms; every pair is computed twice, once from each side;
    striped (CPU) every pair is computed once, by the particle that owns it (the lists
            put owned pairs first, grid.NeighbourLists), which adds the term to its own sums
            and the mirror term to the neighbour's: continuity is symmetric in i and j,
            momentum antisymmetric (Newton's third law). No two threads may add to one
            particle at once, and float atomics cost more than the pair, so the sorted
            slots are cut into stripes at least `reach` wide: a pair of stripe s writes only
            to stripes s and s + 1, so all even stripes run in parallel, then all odd ones,
            each stripe on one thread in slot order (deterministic sums).
"""


import numpy as np
import taichi as ti

from taichi_sph.sph import eos
from taichi_sph.sph.kernel import normalisation, wendland_f, wendland_w
from taichi_sph.sph.mixture import BubblyWater
from taichi_sph.sph.particles import FLUID, PLATE_GHOST, RETIRED, SYMMETRY_GHOST, TANK_GHOST
from taichi_sph.sph.sound_speed import SoundSpeedValues

SCHEDULES = ("full", "striped")
MIN_STRIPE = 256  # slots: narrower stripes would cost more in task overhead than they balance
# Taichi's CPU runtime runs a range-for of fewer than about a thousand iterations on one
# thread; the stripe loop gives each stripe this many iterations, so that it spreads
STRIPE_SPREAD = 1024


# -- the pair equations: pair (i, j)'s terms for i, grad_i W_ij = f x_ij (kernel.wendland_f) --------
@ti.func
def continuity_term(f, u_ij, x_ij):
    """u_ij . grad_i W_ij, before the factor m_j (Eq. 4.1)."""
    return f * u_ij.dot(x_ij)


@ti.func
def pressure_term(p_i, p_j, inv_rho_i, inv_rho_j, f, x_ij):
    """-(p_i + p_j) / (rho_i rho_j) grad_i W_ij, before the factor m_j (Eq. 5.1)."""
    return -((p_i + p_j) * inv_rho_i * inv_rho_j * f) * x_ij


@ti.func
def morris_viscosity_term(nu, inv_rho_i, inv_rho_j, f, r2, eta2, u_ij):
    """Morris' viscous term, mu_i + mu_j = nu (rho_i + rho_j), before the factor m_j (Eq. 5.2)."""
    return (nu * (inv_rho_i + inv_rho_j) * f * r2 / (r2 + eta2)) * u_ij


@ti.func
def riemann_dissipation_term(eta, c, rho_i, rho_j, inv_rho_i, inv_rho_j, f, u_ij, x_ij, r2, skip):
    """The limited Riemann dissipation beta rho_bar (u_L - u_R) / (rho_i rho_j) grad_i W_ij in
    compression, beta = min(eta (u_L - u_R), c), before the factor m_j; to be subtracted from
    the momentum rate (Eq. 10.6). Zero where `skip` (a wall that solves its own Riemann problem,
    or coincident particles, r2 = 0). Written without branches: whether a pair compresses is a
    coin toss for the CPU's branch predictor, and a mispredicted branch costs more than the term."""
    jump = -u_ij.dot(x_ij) / ti.sqrt(r2)  # u_L - u_R along the line from i to j
    compression = ti.max(jump, 0.0)
    beta = ti.min(eta * compression, c)
    rho_bar = 0.5 * (rho_i + rho_j)
    return ti.select(skip, 0.0, beta * rho_bar * compression * inv_rho_i * inv_rho_j * f) * x_ij


@ti.data_oriented
class FluidModel:
    """The water: a body of the step (passes.py) whose passes are the single-phase sweeps."""

    schedules = SCHEDULES  # the pair schedules its sweeps run with
    def __init__(self, scene, particles, grid, lists, boundaries, schedule: str = "full"):
        if schedule not in SCHEDULES:
            raise ValueError(f"schedule = {schedule!r}: expected one of {', '.join(SCHEDULES)}")
        self.p = particles
        self.grid = grid  # point queries (probes, renderer)
        self.lists = lists  # particle pairs
        self.bnd = boundaries
        self.dim = scene.dim
        f = scene.fluid
        self.rho0 = f.rho0
        self.gamma = f.gamma
        # c0 and what derives from it (Tait's B, alpha c0, 2 delta h c0, rho0 g / c0^2, the
        # cavitation floor's density): fields, not constants, so that a grid over c0 compiles once
        self.acoustic = SoundSpeedValues(scene, particles.real)
        # aerated water as a bubbly mixture (fluid.mixture = "bubbly"): its own equation of state
        self.bubbly = eos.is_bubbly(scene)
        if self.bubbly:
            self.mixture = BubblyWater(*eos.mixture_args(scene), particles.real)
        self.nu = f.viscosity / f.rho0
        self.viscous = f.viscosity > 0
        self.alpha = f.artificial_viscosity
        self.diffusive = f.delta_sph > 0  # delta-SPH, coefficient acoustic.diffusion = 2 delta h c0
        # Fourtakas et al. (2019): diffuse only the density's departure from hydrostatics,
        # between fluid particles; d rho / dz of the still tank is -rho0 g / c0^2 (Eq. 10.5)
        self.hydrostatic_diffusion = f.delta_sph > 0 and f.density_diffusion == "fourtakas"
        # the low-dissipation Riemann solver's limiter eta (Zhang, Hu & Adams 2017; Eq. 10.6)
        self.riemann_eta = f.riemann_dissipation
        self.pressure_floor = f.min_pressure is not None
        # the floor is applied to density (acoustic.min_density, where Tait gives min_pressure),
        # so the particle's volume m/rho, not only its pressure, stops at cavitation
        self.min_pressure = f.min_pressure if self.pressure_floor else 0.0
        self.riemann_plate = scene.plate is not None and scene.boundary.plate_ghost_pressure == "riemann"
        self.mirror_plate = scene.boundary.plate_ghost_velocity == "mirror"
        self.riemann_tank = scene.boundary.tank_ghost_pressure == "riemann"
        self.gravity = f.gravity
        self.h = scene.h
        self.a_d = normalisation(scene.dim, scene.h)
        self.mass = scene.particle_mass
        self.support2 = (2.0 * scene.h) ** 2
        self.eta2 = 0.01 * scene.h ** 2
        self.has_plate = scene.plate is not None
        self.hydrostatic_ghosts = scene.boundary.ghost_pressure == "hydrostatic"
        # resolution.symmetry: images across its planes (SYMMETRY_GHOST) are fluid in every rule
        # below, and a wall's Riemann problem is solved with the twin a ghost mirrors (§8.7)
        self.symmetric = bool(scene.symmetry_axes)
        self.min_volume_fraction = 0.5  # interpolation shows "no water" below half a kernel sum
        self.striped = schedule == "striped"
        # the rates sweep's largest |u|^2 and |a|^2 of the step, for the time step (Eq. 9.3)
        self.max_speed2 = ti.field(particles.real, ())
        self.max_accel2 = ti.field(particles.real, ())
        if self.striped:  # each fluid slot's sums (sorted order), one record per slot
            vec = ti.types.vector(scene.dim, particles.real)
            self.continuity_sum = ti.field(particles.real)
            self.momentum_sum = vec.field()
            self.diffusion_sum = ti.field(particles.real)
            ti.root.dense(ti.i, particles.capacity).place(self.continuity_sum, self.momentum_sum, self.diffusion_sum)
            self.kernel_sum = ti.field(particles.real)  # the Shepard filter's
            self.volume_sum = ti.field(particles.real)
            ti.root.dense(ti.i, particles.capacity).place(self.kernel_sum, self.volume_sum)

    def memory_bytes(self) -> int:
        real = 4 if self.p.real == ti.f32 else 8
        return self.p.capacity * real * (4 + self.dim) if self.striped else 0

    # -- point functions ----------------------------------------------------------------
    @ti.func
    def pressure(self, rho):
        p = 0.0
        if ti.static(self.bubbly):
            p = self.mixture.pressure(rho)  # Eq. 16.1
        else:
            b, b_over_rho0 = self.acoustic.tait_b[None], self.acoustic.tait_b_over_rho0[None]
            p = eos.pressure(rho, self.rho0, b, b_over_rho0, self.gamma)
        return p

    @ti.func
    def water_sound_speed(self, rho):
        """The water's sound speed for a Riemann wall's impedance rho c (Eq. 10.4): c0, or the
        bubbly mixture's local sqrt(dP/drho) at rho (Eq. 16.3)."""
        c = 0.0
        if ti.static(self.bubbly):
            c = self.mixture.sound_speed(rho)
        else:
            c = self.acoustic.c0[None]
        return c

    # the questions the integrators, probes and pictures ask of a particle's phase: the water's
    # answers (Simulation.phases; with an air phase, air.AirPhase answers for both)
    @ti.func
    def sound_speed_bound(self):
        """The largest sound speed of the fluid, for the time step's h / (c + |u|) (Eq. 9.3)."""
        return self.acoustic.c0[None]

    @ti.func
    def particle_pressure(self, i, rho):
        return self.pressure(rho)

    @ti.func
    def density_out_of_band(self, i, rho, band):
        """health.DENSITY: |rho / rho0 - 1| > band."""
        return ti.abs(rho / self.rho0 - 1.0) > band

    @ti.func
    def floor_density(self, i, rho):
        """The cavitation floor (Eq. 10.1) where the scene has one."""
        if ti.static(self.pressure_floor):
            rho = ti.max(rho, self.acoustic.min_density[None])
        return rho

    @ti.func
    def gravity_vector(self):
        g = ti.Vector.zero(self.p.real, self.dim)
        g[self.dim - 1] = -self.gravity
        return g

    @ti.func
    def plate_box_or_empty(self, plate_bottom):
        lo = ti.Vector.zero(self.p.real, self.dim)
        hi = ti.Vector.zero(self.p.real, self.dim)
        if ti.static(self.has_plate):
            lo, hi = self.bnd.plate_box(plate_bottom)
        return lo, hi

    @ti.func
    def neighbour(self, first, m, xi, near, lo, hi):
        """Entry m of the neighbour list whose entry 0 is at `first` (lists.entries): (j, x_ij,
        r^2, interacts), where interacts means within the support and visible across the plate
        (near = near_plate(xi))."""
        j = self.lists.table[self.lists.entry(first, m)]
        x_ij = xi - self.p.position_s[j]
        r2 = x_ij.dot(x_ij)
        seen = r2 < self.support2
        if ti.static(self.has_plate):
            if seen:
                seen = self.bnd.visible_from(xi, near, self.p.position_s[j], self.p.tag_s[j], lo, hi)
        return j, x_ij, r2, seen

    # -- the water as a body of the step (passes.py) ------------------------------------------
    @staticmethod
    def initial_state(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The water's slots at t = 0: the lattice, hydrostatic (eos.hydrostatic_density), at
        rest or moving down at fluid.initial_speed."""
        water = scene.fluid_lattice()
        velocity = np.zeros_like(water)
        if scene.fluid.initial_speed:
            velocity[:, -1] = -scene.fluid.initial_speed
        return water, velocity, eos.hydrostatic_density(scene, water[:, -1])

    @staticmethod
    def slot_count(scene) -> int:
        return scene.n_water

    @staticmethod
    def frame_pressure(scene, density: np.ndarray) -> np.ndarray:
        """The water's gauge pressure at its slots' densities (numpy twin of `pressure`)."""
        return eos.water_pressure_np(scene, np.asarray(density, dtype=float))

    def passes(self, role: str, before: tuple) -> tuple:
        """The water's passes for a body role (it is the first body): the single-phase sweeps."""
        run = {"gather": self.gather_pass, "shepard": self.shepard_pass, "rates": self.rates_pass}[role]
        return before + ((role, run),)

    @ti.func
    def gather_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        self.gather(plate_accel)

    @ti.func
    def shepard_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        """The filter (every time.shepard_every steps, Simulation.shepard_due), then the new densities gathered."""
        self.shepard(plate_bottom)
        self.gather_density(plate_accel)

    @ti.func
    def rates_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        self.rates(plate_bottom, self.max_speed2, self.max_accel2)

    # -- sweeps -----------------------------------------------------------------------------
    @ti.func
    def gather(self, plate_accel):
        """Copy every particle into the grid's sorted order, with its density and pressure."""
        for k in range(self.p.n_total()):
            i = self.grid.sorted_id[k]
            self.p.position_s[k] = self.p.position[i]
            self.p.velocity_s[k] = self.p.velocity[i]
            self.p.tag_s[k] = self.p.tag[i]
        self.gather_density(plate_accel)

    @ti.func
    def gather_density(self, plate_accel):
        """Density of each sorted slot from its source; pressure from Tait, and a ghost's by the
        scene's ghost rules (ghost_pressure)."""
        for k in range(self.p.n_total()):
            i = self.grid.sorted_id[k]
            tag = self.p.tag[i]
            if tag != RETIRED:
                s = self.p.source[i]
                rho = self.p.density[s]
                p = self.ghost_pressure(i, s, tag, rho, self.pressure(rho), plate_accel, self.water_sound_speed(rho),
                                        True)
                self.p.density_s[k] = rho
                self.p.inv_density_s[k] = 1.0 / rho
                self.p.pressure_s[k] = p

    @ti.func
    def ghost_pressure(self, i, s, tag, rho, p, plate_accel, c, plate_wall):
        """Slot i's pressure, given its source s's density rho, pressure p and sound speed c: p
        itself for a fluid slot; for a ghost, as options, plus the hydrostatic difference to its
        source with the wall's acceleration (Eq. 8.4), or the wall's Riemann pressure (Eq. 10.4,
        at a plate ghost only where `plate_wall`)."""
        if ti.static(self.hydrostatic_ghosts):
            wall_ghost = tag != FLUID
            if ti.static(self.symmetric):  # an image is fluid (and level with its source)
                wall_ghost = wall_ghost and tag != SYMMETRY_GHOST
            if wall_ghost:
                wall_accel = plate_accel if tag >= PLATE_GHOST else 0.0  # downward
                dz = self.p.position[i][self.dim - 1] - self.p.position[s][self.dim - 1]
                p += rho * (wall_accel - self.gravity) * dz  # Eq. 8.4
        if ti.static(self.riemann_plate):
            if tag >= PLATE_GHOST and plate_wall:
                if ti.static(self.symmetric):  # a twin's ghost: the twin's Riemann problem
                    x_s, u_s = self.bnd.source_twin(i, s)
                    p = self.riemann_ghost_pressure_at(i, x_s, u_s, rho, p, self.mirror_plate, c)
                else:
                    p = self.riemann_ghost_pressure(i, s, rho, p, self.mirror_plate, c)
        if ti.static(self.riemann_tank):
            if tag == TANK_GHOST:  # the tank's ghosts always carry the mirror
                if ti.static(self.symmetric):
                    x_s, u_s = self.bnd.source_twin(i, s)
                    p = self.riemann_ghost_pressure_at(i, x_s, u_s, rho, p, True, c)
                else:
                    p = self.riemann_ghost_pressure(i, s, rho, p, True, c)
        return p

    @ti.func
    def riemann_ghost_pressure(self, ghost, source, rho, p, mirrored: ti.template(), c0):
        """A plate ghost's pressure 2 p* - p, so that the pair (p + p_ghost) / 2 is p*, the
        wall pressure of the one-sided acoustic Riemann problem between the source and the
        plate: p* = p + rho c0 w, w = (V_wall - u) . e the speed at which the wall approaches
        the source, e the unit vector from the ghost to its source (Eq. 10.4). At first contact
        p* is rho c0 V at once, where a copied pressure waits for the first layer to be
        compressed; once the water moves with the plate, w = 0 and p* = p. With the mirrored
        ghost velocity in the continuity equation this is the wall of Zhang, Hu & Adams (2017).
        p* is held at the cavitation floor where there is one. c0 is the source's sound speed."""
        return self.riemann_ghost_pressure_at(ghost, self.p.position[source], self.p.velocity[source], rho, p,
                                              mirrored, c0)

    @ti.func
    def riemann_ghost_pressure_at(self, ghost, x_source, u_source, rho, p, mirrored: ti.template(), c0):
        """riemann_ghost_pressure with the fluid particle the ghost mirrors at x_source, moving at
        u_source: its source, or the source's twin across symmetry planes (Boundaries.source_twin)."""
        e = x_source - self.p.position[ghost]
        r = e.norm()
        wall = p
        if r > 0.0:  # Eq. 10.4
            # w = (V_wall - u) . e, the speed at which the wall closes on its source: the ghost
            # carries V_wall (plate rule) or its mirror 2 V_wall - u (seed's rule) along e
            w = (self.p.velocity[ghost] - u_source).dot(e) / r
            if ti.static(mirrored):
                w *= 0.5
            wall = p + rho * c0 * w
        if ti.static(self.pressure_floor):
            wall = ti.max(wall, self.min_pressure)
        return 2.0 * wall - p

    @ti.func
    def pair_terms(self, k, j, x_ij, r2, ui, rho_i, inv_rho_i, p_i):
        """Pair (i = slot k, j)'s terms, before the factor m: continuity and momentum for i, and
        the delta-SPH sums of i and of j. For j the continuity term is the same and the momentum
        term its opposite."""
        f = wendland_f(ti.sqrt(r2) / self.h, self.a_d, self.h)  # grad W = f x_ij
        u_ij = ui - self.p.velocity_s[j]
        inv_rho_j = self.p.inv_density_s[j]
        continuity = continuity_term(f, u_ij, x_ij)  # Eq. 4.1
        momentum = pressure_term(p_i, self.p.pressure_s[j], inv_rho_i, inv_rho_j, f, x_ij)  # Eq. 5.1
        if ti.static(self.viscous):  # Eq. 5.2
            momentum += morris_viscosity_term(self.nu, inv_rho_i, inv_rho_j, f, r2, self.eta2, u_ij)
        if ti.static(self.alpha > 0):  # Eq. 10.3, Monaghan's artificial viscosity
            approach = u_ij.dot(x_ij)
            if approach < 0.0:
                mu = self.h * approach / (r2 + self.eta2)
                rho_bar = 0.5 * (rho_i + self.p.density_s[j])
                momentum += (self.acoustic.viscosity_speed[None] * mu / rho_bar * f) * x_ij
        diffusion_i = 0.0
        diffusion_j = 0.0
        if ti.static(self.riemann_eta > 0):  # Eq. 10.6: dissipation in compression only
            momentum -= riemann_dissipation_term(self.riemann_eta, self.acoustic.c0[None], rho_i,
                                                 self.p.density_s[j], inv_rho_i, inv_rho_j, f, u_ij, x_ij, r2,
                                                 self.riemann_skip(j, r2))
        if ti.static(self.diffusive):  # Eq. 10.2, delta-SPH
            gap = self.diffusion_gap(j, rho_i, x_ij, self.acoustic.hydrostatic_gradient[None])
            diffusion_i = -gap * f * inv_rho_j
            diffusion_j = gap * f * inv_rho_i
        return continuity, momentum, diffusion_i, diffusion_j

    @ti.func
    def riemann_skip(self, j, r2):
        """Does pair (., j) go without the Riemann dissipation (Eq. 10.6)? Coincident particles
        (no direction), and a ghost of a Riemann wall, which already solves the pair."""
        skip = r2 <= 0.0
        if ti.static(self.riemann_plate):
            skip = skip or self.p.tag_s[j] >= PLATE_GHOST
        if ti.static(self.riemann_tank):
            skip = skip or self.p.tag_s[j] == TANK_GHOST
        return skip

    @ti.func
    def diffusion_gap(self, j, rho_i, x_ij, hydrostatic_gradient):
        """rho_j - rho_i of delta-SPH's pair (Eq. 10.2); with Fourtakas' form, less the still
        tank's difference d rho / dz x_ij,z, and between fluid particles only (Eq. 10.5)."""
        gap = self.p.density_s[j] - rho_i
        if ti.static(self.hydrostatic_diffusion):
            gap -= hydrostatic_gradient * x_ij[self.dim - 1]
            if ti.static(self.symmetric):  # a symmetry image is its fluid twin
                if self.p.tag_s[j] != FLUID and self.p.tag_s[j] != SYMMETRY_GHOST:
                    gap = 0.0
            else:
                if self.p.tag_s[j] != FLUID:
                    gap = 0.0
        return gap

    @ti.func
    def finish_rates(self, k, continuity, momentum, diffusion, g, max_speed2: ti.template(),
                     max_accel2: ti.template()):
        """Slot k's sums into its particle's density rate and acceleration; the maxima for dt."""
        acc = momentum * self.mass + g
        drho = continuity
        if ti.static(self.diffusive):
            drho += self.acoustic.diffusion[None] * diffusion
        self.store_rates(k, drho * self.mass, acc, max_speed2, max_accel2)

    @ti.func
    def store_rates(self, k, drho, acc, max_speed2: ti.template(), max_accel2: ti.template()):
        """Fluid slot k's density rate and acceleration into its particle; the maxima for dt."""
        i = self.grid.sorted_id[k]
        self.p.density_rate[i] = drho
        self.p.acceleration[i] = acc
        # read before the atomic: most particles do not raise the maximum, and an atomic
        # on one shared word from every thread costs more than the read
        ui = self.p.velocity_s[k]
        speed2 = ui.dot(ui)
        accel2 = acc.dot(acc)
        if speed2 > max_speed2[None]:
            ti.atomic_max(max_speed2[None], speed2)
        if accel2 > max_accel2[None]:
            ti.atomic_max(max_accel2[None], accel2)

    @ti.func
    def rates(self, plate_bottom, max_speed2: ti.template(), max_accel2: ti.template()):
        """Continuity and momentum for every fluid particle, in one sweep over the pairs
        (the schedule chosen at construction); also the maxima for dt."""
        if ti.static(self.striped):
            self.rates_striped(plate_bottom, max_speed2, max_accel2)
        else:
            self.rates_full(plate_bottom, max_speed2, max_accel2)

    @ti.func
    def rates_full(self, plate_bottom, max_speed2: ti.template(), max_accel2: ti.template()):
        lo, hi = self.plate_box_or_empty(plate_bottom)
        g = self.gravity_vector()
        for k in range(self.p.n_total()):
            if self.p.tag_s[k] == FLUID:
                continuity, momentum, diffusion = self.rate_sums(k, lo, hi, False)
                self.finish_rates(k, continuity, momentum, diffusion, g, max_speed2, max_accel2)

    @ti.func
    def rates_striped(self, plate_bottom, max_speed2: ti.template(), max_accel2: ti.template()):
        lo, hi = self.plate_box_or_empty(plate_bottom)
        g = self.gravity_vector()
        n = self.p.n_total()
        for k in range(n):
            self.continuity_sum[k] = 0.0
            self.momentum_sum[k] = ti.Vector.zero(self.p.real, self.dim)
            self.diffusion_sum[k] = 0.0
        self.over_stripes(self.owned_pairs, n, lo, hi)
        for k in range(n):
            if self.p.tag_s[k] == FLUID:
                self.finish_rates(k, self.continuity_sum[k], self.momentum_sum[k], self.diffusion_sum[k], g,
                                  max_speed2, max_accel2)

    @ti.func
    def over_stripes(self, visit: ti.template(), n, lo, hi):
        """visit(k, lo, hi) for every slot k < n: the even stripes in parallel, then the odd."""
        for parity in ti.static(range(2)):
            for t in range(self.stripes_of_parity(n, parity) * STRIPE_SPREAD):
                if t % STRIPE_SPREAD == 0:
                    width = self.stripe_width()
                    first = (2 * (t // STRIPE_SPREAD) + parity) * width
                    for k in range(first, ti.min(first + width, n)):  # one thread, in order
                        visit(k, lo, hi)

    @ti.func
    def stripe_width(self):
        return ti.max(self.lists.reach[None] + 1, MIN_STRIPE)

    @ti.func
    def stripes_of_parity(self, n, parity):
        stripes = (n + self.stripe_width() - 1) // self.stripe_width()
        return (stripes + 1 - parity) // 2

    @ti.func
    def for_each_neighbour(self, k, lo, hi, owned: ti.template(), visit: ti.template(), acc: ti.template()):
        """visit(k, j, x_ij, r2, owned, acc) for every neighbour j that fluid slot k interacts
        with (within the support, visible across the plate): over its whole list, or with
        `owned` over its owned pairs only (the striped schedule). `acc` is the caller's local
        struct, passed by reference: the visit reads slot k's constants from it and adds its
        terms to it. The one neighbour loop of the rate, filter and count sweeps."""
        xi = self.p.position_s[k]
        near = False
        if ti.static(self.has_plate):
            near = self.bnd.near_plate(xi, lo, hi)
        first, entries = self.lists.entries(k, owned)
        for m in range(entries):
            j, x_ij, r2, seen = self.neighbour(first, m, xi, near, lo, hi)
            if seen:
                visit(k, j, x_ij, r2, owned, acc)

    @ti.func
    def rate_sums(self, k, lo, hi, owned: ti.template()):
        """Fluid slot k's sums over its whole list; or, with `owned`, over its owned pairs,
        each pair's mirror term added to the fluid neighbour's sums (plain stores: see the
        module)."""
        acc = ti.Struct(ui=self.p.velocity_s[k], rho_i=self.p.density_s[k], inv_rho_i=self.p.inv_density_s[k],
                        p_i=self.p.pressure_s[k], continuity=0.0, momentum=ti.Vector.zero(self.p.real, self.dim),
                        diffusion=0.0)
        self.for_each_neighbour(k, lo, hi, owned, self.add_rate_terms, acc)
        return acc.continuity, acc.momentum, acc.diffusion

    @ti.func
    def add_rate_terms(self, k, j, x_ij, r2, owned: ti.template(), acc: ti.template()):
        c, a, d_i, d_j = self.pair_terms(k, j, x_ij, r2, acc.ui, acc.rho_i, acc.inv_rho_i, acc.p_i)
        acc.continuity += c
        acc.momentum += a
        acc.diffusion += d_i
        if ti.static(owned):
            if self.p.tag_s[j] == FLUID:
                self.continuity_sum[j] = self.continuity_sum[j] + c
                self.momentum_sum[j] = self.momentum_sum[j] - a  # Newton's third law
                if ti.static(self.diffusive):
                    self.diffusion_sum[j] = self.diffusion_sum[j] + d_j

    @ti.func
    def owned_pairs(self, k, lo, hi):
        """Slot k's owned pairs into both sides' sums (the striped schedule's visit)."""
        if self.p.tag_s[k] == FLUID:
            continuity, momentum, diffusion = self.rate_sums(k, lo, hi, True)
            self.continuity_sum[k] = self.continuity_sum[k] + continuity
            self.momentum_sum[k] = self.momentum_sum[k] + momentum
            if ti.static(self.diffusive):
                self.diffusion_sum[k] = self.diffusion_sum[k] + diffusion

    @ti.func
    def shepard(self, plate_bottom):
        """Shepard density filter (the seed applies it every 10 steps); writes slot-order density.
        Both sums are symmetric in the pair (W_ij = W_ji), so the striped schedule applies."""
        lo, hi = self.plate_box_or_empty(plate_bottom)
        w0 = wendland_w(0.0, self.a_d)
        n = self.p.n_total()
        if ti.static(self.striped):
            for k in range(n):
                self.kernel_sum[k] = w0
                self.volume_sum[k] = w0 * self.p.inv_density_s[k]
            self.over_stripes(self.owned_kernel_sums, n, lo, hi)
            for k in range(n):
                if self.p.tag_s[k] == FLUID:
                    self.set_filtered_density(k, self.kernel_sum[k], self.volume_sum[k])
        else:
            for k in range(n):
                if self.p.tag_s[k] == FLUID:
                    kernel_sum, volume_sum = self.kernel_sums(k, lo, hi, False)
                    self.set_filtered_density(k, w0 + kernel_sum, w0 * self.p.inv_density_s[k] + volume_sum)

    @ti.func
    def kernel_sums(self, k, lo, hi, owned: ti.template()):
        """Fluid slot k's sums of W and of W / rho_j over its neighbours (the self term left
        out); with `owned`, over its owned pairs, adding the mirror terms to the neighbour's."""
        acc = ti.Struct(inv_rho_i=self.p.inv_density_s[k], kernel_sum=0.0, volume_sum=0.0)
        self.for_each_neighbour(k, lo, hi, owned, self.add_kernel_terms, acc)
        return acc.kernel_sum, acc.volume_sum

    @ti.func
    def add_kernel_terms(self, k, j, x_ij, r2, owned: ti.template(), acc: ti.template()):
        w = wendland_w(ti.sqrt(r2) / self.h, self.a_d)
        acc.kernel_sum += w
        acc.volume_sum += w * self.p.inv_density_s[j]
        if ti.static(owned):
            if self.p.tag_s[j] == FLUID:
                self.kernel_sum[j] = self.kernel_sum[j] + w
                self.volume_sum[j] = self.volume_sum[j] + w * acc.inv_rho_i

    @ti.func
    def owned_kernel_sums(self, k, lo, hi):
        """Slot k's owned pairs into both sides' Shepard sums (the striped schedule's visit)."""
        if self.p.tag_s[k] == FLUID:
            kernel_sum, volume_sum = self.kernel_sums(k, lo, hi, True)
            self.kernel_sum[k] = self.kernel_sum[k] + kernel_sum
            self.volume_sum[k] = self.volume_sum[k] + volume_sum

    @ti.func
    def set_filtered_density(self, k, kernel_sum, volume_sum):
        rho = kernel_sum / volume_sum  # Eq. 6.1, the self term in both sums
        if ti.static(self.pressure_floor):
            rho = ti.max(rho, self.acoustic.min_density[None])  # Eq. 10.1
        self.p.density[self.grid.sorted_id[k]] = rho

    @ti.func
    def count_pairs(self, plate_bottom) -> ti.i64:
        """Visible neighbours within the support, summed over fluid particles (benchmark)."""
        lo, hi = self.plate_box_or_empty(plate_bottom)
        total = ti.i64(0)
        for k in range(self.p.n_total()):
            if self.p.tag_s[k] == FLUID:
                acc = ti.Struct(count=0)
                self.for_each_neighbour(k, lo, hi, False, self.add_one, acc)
                total += acc.count
        return total

    @ti.func
    def add_one(self, k, j, x_ij, r2, owned: ti.template(), acc: ti.template()):
        acc.count += 1

    @ti.func
    def interpolate(self, x, plate_bottom):
        """Shepard-normalised pressure at point x and the kernel volume sum there.

        Returns (pressure, volume_sum); pressure is 0 (gauge) where the volume sum is below
        `min_volume_fraction`, i.e. where the kernel sees no water."""
        return self.interpolate_over(x, plate_bottom, self.interpolation_volume)

    @ti.func
    def interpolate_water(self, x, plate_bottom):
        """The pictures' pressure field: `interpolate` over the water alone (all of a
        single-phase fluid; air.AirPhase leaves its air out)."""
        return self.interpolate_over(x, plate_bottom, self.interpolation_volume)

    @ti.func
    def interpolation_volume(self, j):
        """Sorted slot j's volume m / rho_j in the interpolation (Eq. 11.1)."""
        return self.mass * self.p.inv_density_s[j]

    @ti.func
    def interpolate_over(self, x, plate_bottom, volume: ti.template()):
        """Eq. 11.1 at point x, each neighbour j weighted by volume(j) (its m_j / rho_j)."""
        lo, hi = self.plate_box_or_empty(plate_bottom)
        weighted = 0.0
        volume_sum = 0.0
        base = self.grid.cell_coord(x)
        # rows at run time, not unrolled as in the list build: a step interpolates at a few
        # dozen points, and five copies of this body cost seconds of compilation per scene
        for row in range(self.grid.n_rows):
            span = self.grid.row_range(base, row)
            for j in range(span[0], span[1]):
                x_j = self.p.position_s[j]
                d = x - x_j
                r2 = d.dot(d)
                if r2 < self.support2:
                    seen = True
                    if ti.static(self.has_plate):
                        seen = self.bnd.visible(x, x_j, self.p.tag_s[j], lo, hi)
                    if seen:
                        vw = volume(j) * wendland_w(ti.sqrt(r2) / self.h, self.a_d)
                        weighted += self.p.pressure_s[j] * vw
                        volume_sum += vw
        value = 0.0
        if volume_sum >= self.min_volume_fraction:
            value = weighted / volume_sum  # Eq. 11.1
        return value, volume_sum
