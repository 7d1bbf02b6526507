"""The air phase: air as SPH particles of its own beside the water (scene `[air] model =
"particles"`; docs/physics.md §15). Scenes without [air] never build this model, so their
kernels are the single-phase FluidModel's, bit for bit.

Storage (as DualSPHysics lays out its phases): one particle set and one neighbour list; the
water in slots [0, n_water), the air in [n_water, n_fluid), so a particle's phase is a
function of its source's slot and needs no state of its own (checkpoints are unchanged); the
gather writes it into the sorted order beside the density (`phase_s`). Ghosts take their
source's phase, density and mass.

Each phase has its own density, mass and equation of state, both gauge, zero at the
atmosphere's pressure p0 (so the edge of the air region is the atmosphere):

    water   p = B ((rho / rho0)^7 - 1),        B = rho0 c0^2 / 7              (Tait, eos.py, Eq. 3.1)
    air     p = p0 ((rho / rho_a)^gamma - 1),  gamma = 1.4, c_a^2 = gamma p0 / rho_a       (Eq. 15.3)

Pairs of one phase keep the single-phase forms (Eq. 4.1, 5.1, 5.2, 10.2, 10.6) with that
phase's mass. A pair across the interface is solved as the acoustic Riemann problem between
the two (Rezavand, Zhang & Hu 2020, as SPHinXsys' multi-phase Riemann integration), with the
phases' reference impedances Z = rho0 c:

    p* = (Z_j p_i + Z_i p_j) / (Z_i + Z_j),   u* = (Z_i u_i + Z_j u_j) / (Z_i + Z_j)          (Eq. 15.4)
    d rho_i / dt += 2 rho_i V_j (u_i - u*) . grad_i W_ij = 2 rho_i V_j Z_j / (Z_i + Z_j) u_ij . grad_i W_ij
    d u_i / dt   -= 2 p* V_j / rho_i grad_i W_ij                                               (Eq. 15.5)

so the water sees the air as a soft surface at the air's pressure (p* ~ p_air, Z_a / Z_w =
3e-4) and the air sees the water as a moving wall (u* ~ u_water); the pair's forces are equal
and opposite. Viscosity across the interface takes the harmonic mean of the two dynamic
viscosities. The Shepard filter and density diffusion act within a phase; the cavitation
floor on the water only. Every rate is computed from both sides of its pair (the "full"
schedule): the mirror terms of the striped schedule are not antisymmetric across phases.
"""

import math

import numpy as np
import taichi as ti

from taichi_sph.sph import eos
from taichi_sph.sph.fluid import FluidModel
from taichi_sph.sph.kernel import wendland_f, wendland_w
from taichi_sph.sph.particles import FLUID, PLATE_GHOST, RETIRED, TANK_GHOST

WATER, AIR = 0, 1
# The air's density band before a run is stopped (health.DENSITY): compressed 20-fold is 66 p0
# (adiabatic), expanded 20-fold a near vacuum; the water keeps limits.max_density_deviation.
AIR_DENSITY_BAND = 20.0


def air_sound_speed(rho0: float, p0: float, gamma: float) -> float:
    """c_a = sqrt(gamma p0 / rho_a): 343.8 m/s for 1.2 kg/m^3 at 101325 Pa and gamma = 1.4."""
    return math.sqrt(gamma * p0 / rho0)


def air_pressure_np(rho, rho0: float, p0: float, gamma: float):
    """The air's gauge pressure at density rho (Eq. 15.3; numpy twin of TwoPhaseFluid.phase_pressure)."""
    return p0 * ((np.asarray(rho) / rho0) ** gamma - 1.0)


def air_density_np(p, rho0: float, p0: float, gamma: float):
    """The density at which the air's gauge pressure is p (Eq. 15.3 inverted)."""
    return rho0 * np.maximum(1.0 + np.asarray(p) / p0, 0.0) ** (1.0 / gamma)


def interface_pressure_np(p_i, p_j, z_i: float, z_j: float):
    """p* of Eq. 15.4 (numpy twin of TwoPhaseFluid.interface_terms' p*)."""
    return (z_j * p_i + z_i * p_j) / (z_i + z_j)


def interface_velocity_np(u_i, u_j, z_i: float, z_j: float):
    """u* of Eq. 15.4."""
    return (z_i * np.asarray(u_i) + z_j * np.asarray(u_j)) / (z_i + z_j)


def initial_state(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and densities of water then air at t = 0: the water hydrostatic
    (eos.hydrostatic_density) and moving down at fluid.initial_speed, the air at rest and
    hydrostatic under its own weight from the top of its region, p = rho_a g (top - z)."""
    water = scene.fluid_lattice()
    rho_w = eos.hydrostatic_density(scene, water[:, -1])
    velocity = np.zeros_like(water)
    if scene.fluid.initial_speed:
        velocity[:, -1] = -scene.fluid.initial_speed
    if scene.air is None:
        return water, velocity, rho_w
    a = scene.air
    air = scene.air_lattice()
    _, hi = scene.air_box()
    rho_a = air_density_np(a.rho0 * scene.fluid.gravity * (hi[-1] - air[:, -1]), a.rho0, a.pressure, a.gamma)
    return (np.concatenate([water, air]), np.concatenate([velocity, np.zeros_like(air)]),
            np.concatenate([rho_w, rho_a]))


def frame_pressure(scene, density: np.ndarray) -> np.ndarray:
    """Gauge pressure of every fluid slot (water, then air) from its phase's equation of state."""
    p = eos.water_pressure_np(scene, np.asarray(density, dtype=float))
    if scene.air is not None:
        a = scene.air
        p[scene.n_water:] = air_pressure_np(np.asarray(density[scene.n_water:], dtype=float), a.rho0, a.pressure,
                                            a.gamma)
    return p


@ti.data_oriented
class TwoPhaseFluid(FluidModel):
    """FluidModel with an air phase: the same neighbour loop, gather and boundaries; the pair
    terms, the rates, the Shepard filter, the interpolation and the health hooks per phase."""

    def __init__(self, scene, particles, grid, lists, boundaries, schedule: str = "full"):
        super().__init__(scene, particles, grid, lists, boundaries, "full")
        a = scene.air
        self.n_water = scene.n_water
        self.air_rho0 = a.rho0
        self.air_p0 = a.pressure
        self.air_gamma = a.gamma
        self.air_c = air_sound_speed(a.rho0, a.pressure, a.gamma)
        # the time step's sound speed: the air's at the most compression its lists make room for
        self.air_c_bound = self.air_c * a.max_compression ** (0.5 * (a.gamma - 1.0))
        self.air_nu = a.viscosity / a.rho0
        self.water_mu = scene.fluid.viscosity
        self.air_mu = a.viscosity
        self.mass_water = scene.particle_mass
        self.mass_air = scene.air_particle_mass
        self.air_diffusion = 2.0 * scene.fluid.delta_sph * scene.h * self.air_c  # Eq. 10.2 with c_a
        self.air_hydrostatic_gradient = a.rho0 * scene.fluid.gravity / self.air_c ** 2  # Eq. 10.5 with c_a
        self.air_viscous = a.viscosity > 0 or scene.fluid.viscosity > 0
        self.phase_s = ti.field(ti.i32, particles.capacity)
        # a water particle nearer the plate's face than this is in contact: no air particle fits between
        self.contact_distance = scene.resolution.dx

    def memory_bytes(self) -> int:
        return super().memory_bytes() + 4 * self.p.capacity

    # -- per phase ----------------------------------------------------------------------------
    @ti.func
    def phase_of_slot(self, i):
        """The phase of fluid slot i (or of a ghost's source slot)."""
        return AIR if i >= self.n_water else WATER

    @ti.func
    def phase_pressure(self, rho, phase):
        p = 0.0
        if phase == AIR:
            p = eos.pressure(rho, self.air_rho0, self.air_p0, self.air_p0 / self.air_rho0, self.air_gamma)  # Eq. 15.3
        else:
            p = self.pressure(rho)  # Eq. 3.1
        return p

    @ti.func
    def sound_speed(self, phase):
        c = self.air_c
        if phase == WATER:
            c = self.acoustic.c0[None]
        return c

    @ti.func
    def wall_sound_speed(self, phase, rho):
        """The c of a Riemann wall's impedance rho c (Eq. 10.4): the air's, or the water's at rho
        (c0, or the bubbly mixture's local one, Eq. 16.3)."""
        c = self.air_c
        if phase == WATER:
            c = self.water_sound_speed(rho)
        return c

    @ti.func
    def impedance(self, phase):
        """The phase's reference impedance Z = rho0 c (Eq. 15.4)."""
        z = self.air_rho0 * self.air_c
        if phase == WATER:
            z = self.rho0 * self.acoustic.c0[None]
        return z

    @ti.func
    def phase_mass(self, phase):
        m = self.mass_air
        if phase == WATER:
            m = self.mass_water
        return m

    # -- the integrators' hooks (fluid slot i, its new density) -------------------------------
    @ti.func
    def sound_speed_bound(self):
        """max(c0, the air's c at air.max_compression), c_a (rho / rho_a)^((gamma - 1) / 2)."""
        return ti.max(self.acoustic.c0[None], self.air_c_bound)

    @ti.func
    def particle_pressure(self, i, rho):
        return self.phase_pressure(rho, self.phase_of_slot(i))

    @ti.func
    def density_out_of_band(self, i, rho, band):
        out = False
        if self.phase_of_slot(i) == AIR:
            ratio = rho / self.air_rho0
            out = ratio > AIR_DENSITY_BAND or ratio < 1.0 / AIR_DENSITY_BAND
        else:
            out = ti.abs(rho / self.rho0 - 1.0) > band
        return out

    @ti.func
    def floor_density(self, i, rho):
        if ti.static(self.pressure_floor):
            if self.phase_of_slot(i) == WATER:
                rho = ti.max(rho, self.acoustic.min_density[None])  # Eq. 10.1, the water's
        return rho

    # -- passes -----------------------------------------------------------------------------
    @ti.func
    def gather(self, plate_accel):
        """Every slot into the sorted order, as the single-phase gather, but a water particle's
        plate ghost stands for the wall only in contact (dry_on_plate)."""
        for k in range(self.p.n_total()):
            i = self.grid.sorted_id[k]
            self.p.position_s[k] = self.p.position[i]
            v = self.p.velocity[i]
            if ti.static(self.has_plate):
                if self.dry_on_plate(i):
                    v = self.p.velocity[self.p.source[i]]  # a free mirror: no wall
            self.p.velocity_s[k] = v
            self.p.tag_s[k] = self.p.tag[i]
        self.gather_density(plate_accel)

    @ti.func
    def dry_on_plate(self, slot):
        """Is `slot` a plate ghost of a water particle farther from the face than contact_distance?
        Then air may lie between the two, and the ghost is a free mirror (its source's velocity
        and pressure), not the plate: the water feels the plate through the air, and as a wall
        only once the air is squeezed out from between (docs/physics.md §15.3)."""
        dry = False
        if self.p.tag[slot] >= PLATE_GHOST:
            s = self.p.source[slot]
            if s < self.n_water:
                gap = self.p.position[s] - self.p.position[slot]
                dry = gap.dot(gap) > 4.0 * self.contact_distance ** 2  # the face is half way
        return dry

    @ti.func
    def gather_density(self, plate_accel):
        """Each sorted slot's phase, density and pressure from its source, by its phase's
        equation of state; the ghost options as the single-phase model's, with the phase's c."""
        for k in range(self.p.n_total()):
            i = self.grid.sorted_id[k]
            tag = self.p.tag[i]
            if tag != RETIRED:
                s = self.p.source[i]
                phase = self.phase_of_slot(s)
                rho = self.p.density[s]
                p = self.phase_pressure(rho, phase)
                if ti.static(self.hydrostatic_ghosts):
                    if tag != FLUID:
                        wall_accel = plate_accel if tag >= PLATE_GHOST else 0.0
                        dz = self.p.position[i][self.dim - 1] - self.p.position[s][self.dim - 1]
                        p += rho * (wall_accel - self.gravity) * dz  # Eq. 8.4
                if ti.static(self.riemann_plate):
                    if tag >= PLATE_GHOST and not self.dry_on_plate(i):
                        p = self.riemann_ghost_pressure(i, s, rho, p, self.mirror_plate,
                                                        self.wall_sound_speed(phase, rho))
                if ti.static(self.riemann_tank):
                    if tag == TANK_GHOST:
                        p = self.riemann_ghost_pressure(i, s, rho, p, True, self.wall_sound_speed(phase, rho))
                self.phase_s[k] = phase
                self.p.density_s[k] = rho
                self.p.inv_density_s[k] = 1.0 / rho
                self.p.pressure_s[k] = p

    @ti.func
    def rates(self, plate_bottom, max_speed2: ti.template(), max_accel2: ti.template()):
        """Continuity and momentum of every fluid particle, each pair from both sides."""
        lo, hi = self.plate_box_or_empty(plate_bottom)
        g = self.gravity_vector()
        for k in range(self.p.n_total()):
            if self.p.tag_s[k] == FLUID:
                phase = self.phase_s[k]
                acc = ti.Struct(ui=self.p.velocity_s[k], rho_i=self.p.density_s[k], inv_rho_i=self.p.inv_density_s[k],
                                p_i=self.p.pressure_s[k], phase=phase, z_i=self.impedance(phase),
                                continuity=0.0, momentum=ti.Vector.zero(self.p.real, self.dim), diffusion=0.0)
                self.for_each_neighbour(k, lo, hi, False, self.add_two_phase_terms, acc)
                drho = acc.continuity
                if ti.static(self.diffusive):
                    coefficient = self.air_diffusion
                    if phase == WATER:
                        coefficient = self.acoustic.diffusion[None]
                    drho += coefficient * acc.diffusion
                self.store_rates(k, drho, acc.momentum + g, max_speed2, max_accel2)

    @ti.func
    def store_rates(self, k, drho, accel, max_speed2: ti.template(), max_accel2: ti.template()):
        i = self.grid.sorted_id[k]
        self.p.density_rate[i] = drho
        self.p.acceleration[i] = accel
        ui = self.p.velocity_s[k]
        speed2 = ui.dot(ui)
        accel2 = accel.dot(accel)
        if speed2 > max_speed2[None]:
            ti.atomic_max(max_speed2[None], speed2)
        if accel2 > max_accel2[None]:
            ti.atomic_max(max_accel2[None], accel2)

    @ti.func
    def add_two_phase_terms(self, k, j, x_ij, r2, owned: ti.template(), acc: ti.template()):
        """Pair (k, j)'s terms for k, masses included: one phase's forms, or the interface's."""
        f = wendland_f(ti.sqrt(r2) / self.h, self.a_d, self.h)  # grad W = f x_ij
        u_ij = acc.ui - self.p.velocity_s[j]
        inv_rho_j = self.p.inv_density_s[j]
        phase_j = self.phase_s[j]
        m_j = self.phase_mass(phase_j)
        if phase_j == acc.phase:
            acc.continuity += m_j * f * u_ij.dot(x_ij)  # Eq. 4.1
            momentum = -((acc.p_i + self.p.pressure_s[j]) * acc.inv_rho_i * inv_rho_j * f) * x_ij  # Eq. 5.1
            if ti.static(self.air_viscous):  # Eq. 5.2 with the phase's nu
                nu = self.air_nu
                if acc.phase == WATER:
                    nu = self.nu
                momentum += (nu * (acc.inv_rho_i + inv_rho_j) * f * r2 / (r2 + self.eta2)) * u_ij
            if ti.static(self.riemann_eta > 0):  # Eq. 10.6, within the phase
                momentum += self.riemann_dissipation(k, j, x_ij, r2, u_ij, acc.inv_rho_i, inv_rho_j, f, acc.phase)
            acc.momentum += m_j * momentum
            if ti.static(self.diffusive):  # Eq. 10.2 within the phase
                gap = self.p.density_s[j] - acc.rho_i
                if ti.static(self.hydrostatic_diffusion):  # Eq. 10.5, fluid pairs only
                    gradient = self.air_hydrostatic_gradient
                    if acc.phase == WATER:
                        gradient = self.acoustic.hydrostatic_gradient[None]
                    gap -= gradient * x_ij[self.dim - 1]
                    if self.p.tag_s[j] != FLUID:
                        gap = 0.0
                acc.diffusion += -gap * f * m_j * inv_rho_j
        else:  # the interface's Riemann problem, Eq. 15.4-15.5
            z_j = self.impedance(phase_j)
            volume_j = m_j * inv_rho_j
            p_star = (z_j * acc.p_i + acc.z_i * self.p.pressure_s[j]) / (acc.z_i + z_j)
            acc.continuity += 2.0 * acc.rho_i * volume_j * z_j / (acc.z_i + z_j) * f * u_ij.dot(x_ij)
            momentum = -(2.0 * p_star * volume_j * acc.inv_rho_i * f) * x_ij
            if ti.static(self.air_viscous):  # Eq. 5.2 with the harmonic mean of mu_i, mu_j
                mu_ij = 2.0 * self.water_mu * self.air_mu / (self.water_mu + self.air_mu + 1e-30)
                momentum += (2.0 * mu_ij * volume_j * acc.inv_rho_i * f * r2 / (r2 + self.eta2)) * u_ij
            acc.momentum += momentum

    @ti.func
    def riemann_dissipation(self, k, j, x_ij, r2, u_ij, inv_rho_i, inv_rho_j, f, phase):
        """The limited Riemann dissipation of Eq. 10.6 within a phase (c of the phase)."""
        term = ti.Vector.zero(self.p.real, self.dim)
        if r2 > 0.0:
            jump = -u_ij.dot(x_ij) / ti.sqrt(r2)
            if jump > 0.0:
                skip = False
                if ti.static(self.riemann_plate):
                    skip = self.p.tag_s[j] >= PLATE_GHOST
                if ti.static(self.riemann_tank):
                    skip = skip or self.p.tag_s[j] == TANK_GHOST
                if not skip:
                    beta = ti.min(self.riemann_eta * jump, self.sound_speed(phase))
                    rho_bar = 0.5 * (self.p.density_s[k] + self.p.density_s[j])
                    term = -(beta * rho_bar * jump * inv_rho_i * inv_rho_j * f) * x_ij
        return term

    @ti.func
    def shepard(self, plate_bottom):
        """The Shepard filter within each phase (Eq. 6.1 over the neighbours of the particle's phase)."""
        lo, hi = self.plate_box_or_empty(plate_bottom)
        w0 = wendland_w(0.0, self.a_d)
        for k in range(self.p.n_total()):
            if self.p.tag_s[k] == FLUID:
                acc = ti.Struct(phase=self.phase_s[k], kernel_sum=w0, volume_sum=w0 * self.p.inv_density_s[k])
                self.for_each_neighbour(k, lo, hi, False, self.add_phase_kernel_terms, acc)
                rho = acc.kernel_sum / acc.volume_sum  # Eq. 6.1
                i = self.grid.sorted_id[k]
                self.p.density[i] = self.floor_density(i, rho)

    @ti.func
    def add_phase_kernel_terms(self, k, j, x_ij, r2, owned: ti.template(), acc: ti.template()):
        if self.phase_s[j] == acc.phase:
            w = wendland_w(ti.sqrt(r2) / self.h, self.a_d)
            acc.kernel_sum += w
            acc.volume_sum += w * self.p.inv_density_s[j]

    @ti.func
    def interpolation_volume(self, j, water_only: ti.template()):
        """Slot j's volume m_j / rho_j with its phase's mass (Eq. 11.1): a probe in the air reads
        the air's pressure; the pictures (water_only) leave the air out."""
        volume = self.phase_mass(self.phase_s[j]) * self.p.inv_density_s[j]
        if ti.static(water_only):
            if self.phase_s[j] != WATER:
                volume = 0.0
        return volume
