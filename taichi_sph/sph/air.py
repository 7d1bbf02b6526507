"""The air phase: air as SPH particles of its own beside the water (scene `[air] model =
"particles"`; docs/physics.md §15), a body of the step (passes.py) with its relations to the
water. Scenes without [air] have no such body: none of this module's code is in their step,
whose kernels are the single-phase FluidModel's, bit for bit.

The body joins the water's passes (AirPhase.passes):
    gather   after the water's gather, "air.gather": each sorted slot's phase, the air's
             pressure from its own equation of state, and a water particle's plate ghost a
             free mirror while air may lie between the two (dry_on_plate);
    shepard  "air.shepard", the filter within each phase, in place of the water's;
    rates    "air.rates", one sweep of both phases in place of the water's: a pair of one phase
             by the water's equations (fluid.py's pair terms) with that phase's mass, nu and
             c; a pair across the interface by the relation between the two (Eq. 15.4-15.5).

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
phase's mass; the Riemann limiter's cap (Eq. 10.6) is the pair's mean local sound speed. A pair
across the interface is solved as the acoustic Riemann problem between the two (Rezavand,
Zhang & Hu 2020, as SPHinXsys' multi-phase Riemann integration), each side with its own
impedance Z = rho c, at its density and its local sound speed (the water's c0, or the bubbly
mixture's c(rho), Eq. 16.3; the air's c_a(rho) = c_a (rho / rho_a)^((gamma - 1) / 2)):

    p* = (Z_j p_i + Z_i p_j) / (Z_i + Z_j),   u* = (Z_i u_i + Z_j u_j) / (Z_i + Z_j)          (Eq. 15.4)
    d rho_i / dt += 2 rho_i V_j (u_i - u*) . grad_i W_ij = 2 rho_i V_j Z_j / (Z_i + Z_j) u_ij . grad_i W_ij
    d u_i / dt   -= 2 p* V_j / rho_i grad_i W_ij                                               (Eq. 15.5)

so the water sees the air as a soft surface at the air's pressure (p* ~ p_air, Z_a / Z_w =
3e-4 at rest) and the air sees the water as a moving wall (u* ~ u_water); the pair's forces are
equal and opposite (p* is symmetric in the pair). Viscosity across the interface takes the
harmonic mean of the two dynamic viscosities. The Shepard filter and density diffusion act
within a phase; the cavitation floor on the water only. Every rate is computed from both
sides of its pair (the "full" schedule): the mirror terms of the striped schedule are not
antisymmetric across phases.
"""

import math

import numpy as np
import taichi as ti

from taichi_sph.sph import eos
from taichi_sph.sph.fluid import continuity_term, morris_viscosity_term, pressure_term, riemann_dissipation_term
from taichi_sph.sph.kernel import wendland_f, wendland_w
from taichi_sph.sph.particles import FLUID, PLATE_GHOST, RETIRED

WATER, AIR = 0, 1
# The air's density band before a run is stopped (health.DENSITY): compressed 20-fold is 66 p0
# (adiabatic), expanded 20-fold a near vacuum; the water keeps limits.max_density_deviation.
AIR_DENSITY_BAND = 20.0


def air_sound_speed(rho0: float, p0: float, gamma: float) -> float:
    """c_a = sqrt(gamma p0 / rho_a): 343.8 m/s for 1.2 kg/m^3 at 101325 Pa and gamma = 1.4."""
    return math.sqrt(gamma * p0 / rho0)


def air_pressure_np(rho, rho0: float, p0: float, gamma: float):
    """The air's gauge pressure at density rho (Eq. 15.3; numpy twin of AirPhase.air_pressure)."""
    return p0 * ((np.asarray(rho) / rho0) ** gamma - 1.0)


def air_local_sound_speed_np(rho, rho0: float, p0: float, gamma: float):
    """The air's local sound speed c_a (rho / rho_a)^((gamma - 1) / 2) = sqrt(gamma (p0 + p) / rho)
    (Eq. 15.6; numpy twin of AirPhase.air_local_sound_speed)."""
    return air_sound_speed(rho0, p0, gamma) * (np.asarray(rho) / rho0) ** (0.5 * (gamma - 1.0))


def air_density_np(p, rho0: float, p0: float, gamma: float):
    """The density at which the air's gauge pressure is p (Eq. 15.3 inverted)."""
    return rho0 * np.maximum(1.0 + np.asarray(p) / p0, 0.0) ** (1.0 / gamma)


def interface_pressure_np(p_i, p_j, z_i: float, z_j: float):
    """p* of Eq. 15.4 (numpy twin of AirPhase.add_interface_terms' p*)."""
    return (z_j * p_i + z_i * p_j) / (z_i + z_j)


def interface_velocity_np(u_i, u_j, z_i: float, z_j: float):
    """u* of Eq. 15.4."""
    return (z_i * np.asarray(u_i) + z_j * np.asarray(u_j)) / (z_i + z_j)


@ti.data_oriented
class AirPhase:
    """The air body: its particles (fluid slots [n_water, n_fluid)), its equation of state and
    constants, the passes it joins, and what the integrators, probes and pictures ask of a
    particle's phase, for both phases (Simulation.phases)."""

    schedules = ("full",)  # every rate from both sides of its pair: the striped schedule's mirror
    # terms are not antisymmetric across the interface

    def __init__(self, scene, water):
        a = scene.air
        self.water = water
        self.p = water.p
        self.grid = water.grid
        self.dim = water.dim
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
        self.viscous = a.viscosity > 0 or scene.fluid.viscosity > 0
        self.phase_s = ti.field(ti.i32, self.p.capacity)
        # each sorted slot's local sound speed, its phase's at its density (the interface's
        # impedances rho c, the Riemann limiter's cap, the air's Riemann wall)
        self.sound_speed_s = ti.field(self.p.real, self.p.capacity)
        # a water particle nearer the plate's face than this is in contact: no air particle fits between
        self.contact_distance = scene.resolution.dx

    def memory_bytes(self) -> int:
        real = 4 if self.p.real == ti.f32 else 8
        return (4 + real) * self.p.capacity

    # -- the body's slots ---------------------------------------------------------------------
    @staticmethod
    def slot_count(scene) -> int:
        return scene.n_fluid - scene.n_water

    @staticmethod
    def initial_state(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The air's slots at t = 0: its lattice at rest, hydrostatic under its own weight from
        the top of its region, p = rho_a g (top - z)."""
        a = scene.air
        air = scene.air_lattice()
        _, hi = scene.air_box()
        rho_a = air_density_np(a.rho0 * scene.fluid.gravity * (hi[-1] - air[:, -1]), a.rho0, a.pressure, a.gamma)
        return air, np.zeros_like(air), rho_a

    @staticmethod
    def frame_pressure(scene, density: np.ndarray) -> np.ndarray:
        a = scene.air
        return air_pressure_np(np.asarray(density, dtype=float), a.rho0, a.pressure, a.gamma)

    @staticmethod
    def crowding(scene) -> float:
        """The neighbour lists' room a row (NeighbourLists): the air's most compression."""
        return scene.air.max_compression

    # -- per phase ----------------------------------------------------------------------------
    @ti.func
    def phase_of_slot(self, i):
        """The phase of fluid slot i (or of a ghost's source slot)."""
        return AIR if i >= self.n_water else WATER

    @ti.func
    def air_pressure(self, rho):
        return eos.pressure(rho, self.air_rho0, self.air_p0, self.air_p0 / self.air_rho0, self.air_gamma)  # Eq. 15.3

    @ti.func
    def air_local_sound_speed(self, rho):
        """c_a (rho / rho_a)^((gamma - 1) / 2), the adiabatic air's sound speed at rho (Eq. 15.6)."""
        return self.air_c * ti.pow(rho / self.air_rho0, 0.5 * (self.air_gamma - 1.0))

    @ti.func
    def phase_pressure(self, rho, phase):
        p = 0.0
        if phase == AIR:
            p = self.air_pressure(rho)  # Eq. 15.3
        else:
            p = self.water.pressure(rho)  # Eq. 3.1
        return p

    @ti.func
    def phase_mass(self, phase):
        m = self.mass_air
        if phase == WATER:
            m = self.mass_water
        return m

    # -- what the integrators, probes and pictures ask (fluid slot i, its new density) ---------
    @ti.func
    def sound_speed_bound(self):
        """max(c0, the air's c at air.max_compression), c_a (rho / rho_a)^((gamma - 1) / 2)."""
        return ti.max(self.water.acoustic.c0[None], self.air_c_bound)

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
            out = self.water.density_out_of_band(i, rho, band)
        return out

    @ti.func
    def floor_density(self, i, rho):
        """The cavitation floor (Eq. 10.1) on the water only."""
        if self.phase_of_slot(i) == WATER:
            rho = self.water.floor_density(i, rho)
        return rho

    @ti.func
    def interpolation_volume(self, j):
        """Slot j's volume m_j / rho_j with its phase's mass (Eq. 11.1): a probe in the air reads
        the air's pressure."""
        return self.phase_mass(self.phase_s[j]) * self.p.inv_density_s[j]

    @ti.func
    def water_volume(self, j):
        """The pictures' volume: the water's, the air's left out."""
        volume = self.interpolation_volume(j)
        if self.phase_s[j] != WATER:
            volume = 0.0
        return volume

    @ti.func
    def interpolate(self, x, plate_bottom):
        return self.water.interpolate_over(x, plate_bottom, self.interpolation_volume)

    @ti.func
    def interpolate_water(self, x, plate_bottom):
        return self.water.interpolate_over(x, plate_bottom, self.water_volume)

    # -- the passes it joins (passes.py) ------------------------------------------------------
    def passes(self, role: str, before: tuple) -> tuple:
        if role == "gather":
            return before + (("air.gather", self.gather_pass),)
        return ((f"air.{role}", {"shepard": self.shepard_pass, "rates": self.rates_pass}[role]),)

    @ti.func
    def gather_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        self.gather_phases(plate_accel)

    @ti.func
    def shepard_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        """The filter within each phase, then the new densities gathered (the water's and the air's)."""
        self.shepard(plate_bottom)
        self.water.gather_density(plate_accel)
        self.gather_phases(plate_accel)

    @ti.func
    def rates_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        self.rates(plate_bottom)

    # -- gather ---------------------------------------------------------------------------------
    @ti.func
    def gather_phases(self, plate_accel):
        """After the water's gather: each sorted slot's phase and local sound speed (the water's
        FluidModel.water_sound_speed, the air's air_local_sound_speed); an air slot's pressure by
        the air's equation of state and the ghost rules with its c (FluidModel.ghost_pressure);
        a water particle's plate ghost out of contact a free mirror (dry_on_plate)."""
        for k in range(self.p.n_total()):
            i = self.grid.sorted_id[k]
            tag = self.p.tag[i]
            if tag != RETIRED:
                s = self.p.source[i]
                phase = self.phase_of_slot(s)
                self.phase_s[k] = phase
                rho = self.p.density[s]
                if phase == AIR:
                    c = self.air_local_sound_speed(rho)
                    self.sound_speed_s[k] = c
                    self.p.pressure_s[k] = self.water.ghost_pressure(i, s, tag, rho, self.air_pressure(rho),
                                                                     plate_accel, c, True)
                else:
                    self.sound_speed_s[k] = self.water.water_sound_speed(rho)
                if ti.static(self.water.has_plate):
                    if self.dry_on_plate(i):
                        self.p.velocity_s[k] = self.p.velocity[s]  # a free mirror: no wall
                        self.p.pressure_s[k] = self.water.ghost_pressure(i, s, tag, rho, self.water.pressure(rho),
                                                                         plate_accel,
                                                                         self.water.water_sound_speed(rho), False)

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

    # -- rates: one sweep of both phases --------------------------------------------------------
    @ti.func
    def rates(self, plate_bottom):
        """Continuity and momentum of every fluid particle, each pair from both sides."""
        w = self.water
        lo, hi = w.plate_box_or_empty(plate_bottom)
        g = w.gravity_vector()
        for k in range(self.p.n_total()):
            if self.p.tag_s[k] == FLUID:
                phase = self.phase_s[k]
                rho_i = self.p.density_s[k]
                acc = ti.Struct(ui=self.p.velocity_s[k], rho_i=rho_i, inv_rho_i=self.p.inv_density_s[k],
                                p_i=self.p.pressure_s[k], phase=phase, c_i=self.sound_speed_s[k],
                                z_i=rho_i * self.sound_speed_s[k],
                                continuity=0.0, momentum=ti.Vector.zero(self.p.real, self.dim), diffusion=0.0)
                w.for_each_neighbour(k, lo, hi, False, self.add_pair_terms, acc)
                drho = acc.continuity
                if ti.static(w.diffusive):
                    coefficient = self.air_diffusion
                    if phase == WATER:
                        coefficient = w.acoustic.diffusion[None]
                    drho += coefficient * acc.diffusion
                w.store_rates(k, drho, acc.momentum + g, w.max_speed2, w.max_accel2)

    @ti.func
    def add_pair_terms(self, k, j, x_ij, r2, owned: ti.template(), acc: ti.template()):
        """Pair (k, j)'s terms for k, masses included: one phase's, or the interface's."""
        w = self.water
        f = wendland_f(ti.sqrt(r2) / w.h, w.a_d, w.h)  # grad W = f x_ij
        u_ij = acc.ui - self.p.velocity_s[j]
        inv_rho_j = self.p.inv_density_s[j]
        phase_j = self.phase_s[j]
        m_j = self.phase_mass(phase_j)
        if phase_j == acc.phase:
            self.add_phase_terms(j, x_ij, r2, f, u_ij, inv_rho_j, m_j, acc)
        else:
            self.add_interface_terms(j, x_ij, r2, f, u_ij, inv_rho_j, m_j, acc)

    @ti.func
    def add_phase_terms(self, j, x_ij, r2, f, u_ij, inv_rho_j, m_j, acc: ti.template()):
        """A pair of one phase: the water's equations (Eq. 4.1, 5.1, 5.2, 10.2, 10.6) with the
        phase's mass m_j and nu, the Riemann limiter capped at the pair's mean local c."""
        w = self.water
        acc.continuity += continuity_term(m_j * f, u_ij, x_ij)  # Eq. 4.1
        momentum = pressure_term(acc.p_i, self.p.pressure_s[j], acc.inv_rho_i, inv_rho_j, f, x_ij)  # Eq. 5.1
        if ti.static(self.viscous):  # Eq. 5.2 with the phase's nu
            nu = self.air_nu
            if acc.phase == WATER:
                nu = w.nu
            momentum += morris_viscosity_term(nu, acc.inv_rho_i, inv_rho_j, f, r2, w.eta2, u_ij)
        if ti.static(w.riemann_eta > 0):  # Eq. 10.6, capped at the pair's local c
            c_ij = 0.5 * (acc.c_i + self.sound_speed_s[j])
            momentum -= riemann_dissipation_term(w.riemann_eta, c_ij, acc.rho_i,
                                                 self.p.density_s[j], acc.inv_rho_i, inv_rho_j, f, u_ij, x_ij, r2,
                                                 w.riemann_skip(j, r2))
        acc.momentum += m_j * momentum
        if ti.static(w.diffusive):  # Eq. 10.2 (10.5) with the phase's d rho / dz
            gradient = self.air_hydrostatic_gradient
            if acc.phase == WATER:
                gradient = w.acoustic.hydrostatic_gradient[None]
            acc.diffusion += -w.diffusion_gap(j, acc.rho_i, x_ij, gradient) * f * m_j * inv_rho_j

    @ti.func
    def add_interface_terms(self, j, x_ij, r2, f, u_ij, inv_rho_j, m_j, acc: ti.template()):
        """A pair across the interface: the acoustic Riemann problem between the two particles,
        each side's impedance rho c at its own density and local c (Eq. 15.4-15.5)."""
        z_j = self.p.density_s[j] * self.sound_speed_s[j]
        volume_j = m_j * inv_rho_j
        p_star = (z_j * acc.p_i + acc.z_i * self.p.pressure_s[j]) / (acc.z_i + z_j)  # Eq. 15.4
        acc.continuity += 2.0 * acc.rho_i * volume_j * z_j / (acc.z_i + z_j) * f * u_ij.dot(x_ij)  # Eq. 15.5
        momentum = -(2.0 * p_star * volume_j * acc.inv_rho_i * f) * x_ij  # Eq. 15.5
        if ti.static(self.viscous):  # Eq. 5.2 with the harmonic mean of mu_i, mu_j
            mu_ij = 2.0 * self.water_mu * self.air_mu / (self.water_mu + self.air_mu + 1e-30)
            momentum += (2.0 * mu_ij * volume_j * acc.inv_rho_i * f * r2 / (r2 + self.water.eta2)) * u_ij
        acc.momentum += momentum

    # -- the Shepard filter within each phase ----------------------------------------------------
    @ti.func
    def shepard(self, plate_bottom):
        """The Shepard filter within each phase (Eq. 6.1 over the neighbours of the particle's phase)."""
        w = self.water
        lo, hi = w.plate_box_or_empty(plate_bottom)
        w0 = wendland_w(0.0, w.a_d)
        for k in range(self.p.n_total()):
            if self.p.tag_s[k] == FLUID:
                acc = ti.Struct(phase=self.phase_s[k], kernel_sum=w0, volume_sum=w0 * self.p.inv_density_s[k])
                w.for_each_neighbour(k, lo, hi, False, self.add_phase_kernel_terms, acc)
                rho = acc.kernel_sum / acc.volume_sum  # Eq. 6.1
                i = self.grid.sorted_id[k]
                self.p.density[i] = self.floor_density(i, rho)

    @ti.func
    def add_phase_kernel_terms(self, k, j, x_ij, r2, owned: ti.template(), acc: ti.template()):
        if self.phase_s[j] == acc.phase:
            w = wendland_w(ti.sqrt(r2) / self.water.h, self.water.a_d)
            acc.kernel_sum += w
            acc.volume_sum += w * self.p.inv_density_s[j]
