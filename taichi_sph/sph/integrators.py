"""The time integrators' update of one particle (docs/physics.md §9), as ti.funcs for the step
and numpy twins for tests. Both schemes take a^n and (d rho/dt)^n from state n.

Euler, the seed's scheme (Eq. 9.1):
    u^{n+1} = u^n + a^n dt,   x^{n+1} = x^n + (u^n + u^{n+1}) dt / 2,   rho^{n+1} = rho^n + (d rho/dt)^n dt

Verlet (Monaghan 1994, as DualSPHysics uses it; Eq. 9.2), neutrally stable for w dt < 1:
    u^{n+1} = u^{n-1} + 2 a^n dt,   rho^{n+1} = rho^{n-1} + 2 (d rho/dt)^n dt,
    x^{n+1} = x^n + u^n dt + a^n dt^2 / 2   (the same position update as Euler's)

Symplectic (the predictor-corrector of DualSPHysics, Gomez-Gesteira et al. 2012; Eq. 9.4),
two neighbour sweeps per step, second order and stable to about twice Verlet's time step:
    predictor:  x^{n+1/2} = x^n + dt/2 u^n,  u^{n+1/2} = u^n + dt/2 a^n,  rho^{n+1/2} = rho^n + dt/2 (d rho/dt)^n
    corrector:  u^{n+1} = u^n + dt a^{n+1/2},  x^{n+1} = x^n + dt (u^n + u^{n+1}) / 2,
                rho^{n+1} = rho^n (2 - eps) / (2 + eps),  eps = -(d rho/dt)^{n+1/2} dt / rho^{n+1/2}

Lagged symplectic ("symplectic1", Eq. 9.5), one neighbour sweep per step: Eq. 9.4 with the
predictor's rates taken from the previous step's sweep (at n - 1/2) instead of a sweep at n:
    predictor:  x^{n+1/2} = x^n + dt/2 u^n,  u^{n+1/2} = u^n + dt/2 a^{n-1/2},
                rho^{n+1/2} = rho^n + dt/2 (d rho/dt)^{n-1/2}
    corrector:  Eq. 9.4's, from the one sweep at n + 1/2 (whose rates the next step's predictor uses)
"""

import taichi as ti

from taichi_sph.sph.health import (
    DENSITY,
    DT_COLLAPSE,
    GHOST_OVERFLOW,
    INSIDE_PLATE,
    NOT_FINITE,
    PRESSURE,
    PRESSURE_FACTOR,
    THROUGH_WALL,
)
from taichi_sph.sph.particles import FLUID, RETIRED


@ti.func
def euler(x, u, rho, a, drho, dt):
    """(x, u, rho) at n+1 by the seed's Euler step (Eq. 9.1)."""
    u1 = u + a * dt
    x1 = x + 0.5 * (u + u1) * dt  # = x + u dt + a dt^2 / 2
    rho1 = rho + drho * dt
    return x1, u1, rho1


@ti.func
def verlet_leap(u_prev, rho_prev, a, drho, dt):
    """(u, rho) at n+1 from state n-1 by the Verlet leapfrog in time (Eq. 9.2); x is Euler's."""
    return u_prev + 2.0 * dt * a, rho_prev + 2.0 * dt * drho


@ti.func
def symplectic_predict(x, u, rho, a, drho, half):
    """(x, u, rho) at n + 1/2 from state n and its rates, half = dt / 2 (Eq. 9.4, predictor)."""
    return x + half * u, u + half * a, rho + half * drho


def symplectic_predict_np(x, u, rho, a, drho, half):
    """numpy twin of `symplectic_predict`."""
    return x + half * u, u + half * a, rho + half * drho


@ti.func
def symplectic_correct(x, u, rho, rho_half, a_half, drho_half, dt):
    """(x, u, rho) at n+1 from state n and the rates at n + 1/2 (Eq. 9.4, corrector)."""
    u1 = u + a_half * dt
    eps = -drho_half / rho_half * dt
    return x + 0.5 * (u + u1) * dt, u1, rho * (2.0 - eps) / (2.0 + eps)


def symplectic_correct_np(x, u, rho, rho_half, a_half, drho_half, dt):
    """numpy twin of `symplectic_correct`."""
    u1 = u + a_half * dt
    eps = -drho_half / rho_half * dt
    return x + 0.5 * (u + u1) * dt, u1, rho * (2.0 - eps) / (2.0 + eps)


def euler_np(x, u, rho, a, drho, dt):
    """numpy twin of `euler`."""
    u1 = u + a * dt
    return x + 0.5 * (u + u1) * dt, u1, rho + drho * dt


def verlet_leap_np(u_prev, rho_prev, a, drho, dt):
    """numpy twin of `verlet_leap`."""
    return u_prev + 2.0 * dt * a, rho_prev + 2.0 * dt * drho


@ti.data_oriented
class TimeStepper:
    """The time step (Eq. 9.3), each scheme's update of the fluid (Eq. 9.1, 9.2, 9.4, 9.5) and the
    health checks of the new state (docs/physics.md §13), on the device inside the step.

    It raises a flag in `health` (code, particle, flags raised, a particle retired) for the host
    to read; `position_at_build` and `max_drift2` belong to the neighbour lists, whose drift
    each accepted state updates."""

    def __init__(self, scene, particles, fluid, phases, boundaries, position_at_build, max_drift2):
        """fluid: the water (fluid.FluidModel), whose rates sweep raises the step's maxima;
        phases: what answers a particle's phase's questions (Simulation.phases)."""
        self.particles, self.fluid, self.phases, self.boundaries = particles, fluid, phases, boundaries
        self.position_at_build, self.max_drift2 = position_at_build, max_drift2
        real, dim, n = particles.real, scene.dim, particles.n_fluid
        self.dim = dim
        self.max_speed2, self.max_accel2 = fluid.max_speed2, fluid.max_accel2
        self.dt_field = ti.field(real, ())
        # one level of resolution.levels (sph/levels.py): every level steps with one dt, the
        # finest level's own (at most dt_cap, the coarser levels' own of the step before),
        # imposed on the coarser ones (dt_imposed > 0); dt_own is the level's own choice
        self.coupled = scene.level_region is not None
        if self.coupled:
            self.dt_own, self.dt_cap, self.dt_imposed = (ti.field(real, ()) for _ in range(3))
            self.dt_cap[None] = 1.0e30
        self.health = ti.field(ti.i32, 4)
        self.verlet = scene.time.scheme == "verlet"
        self.symplectic = scene.time.scheme == "symplectic"
        # the lagged scheme (Eq. 9.5): its rates a^{n-1/2}, (d rho/dt)^{n-1/2} stay in the
        # particles' acceleration and density_rate from one step's sweep to the next's predictor
        self.lagged = scene.time.scheme == "symplectic1"
        if self.symplectic or self.lagged:  # state n, kept through the two stages
            self.position_n = ti.Vector.field(dim, real, n)
            self.velocity_n = ti.Vector.field(dim, real, n)
            self.density_n = ti.field(real, n)
        if self.verlet:  # state n-1, for the leapfrog in time
            self.velocity_prev = ti.Vector.field(dim, real, n)
            self.density_prev = ti.field(real, n)
        self.has_plate = scene.plate is not None
        self.domain_top = scene.tank.height
        self.cfl = scene.time.cfl
        self.h = scene.h
        self.acoustic = fluid.acoustic  # c0 and PRESSURE_FACTOR rho0 c0, written by the host
        self.min_dt = scene.limits.min_dt
        self.max_density_deviation = scene.limits.max_density_deviation
        # the pressure health check (health.PRESSURE): its plate-speed and hydrostatic parts; the
        # speed in a field, not a compile-time constant, so that cases differing only in the
        # plate's speed share their compiled kernels (a sweep over velocities compiles once)
        self.pressure_cap_speed = ti.field(real, ())
        self.pressure_cap_speed[None] = scene.largest_plate_speed
        self.pressure_cap_static = PRESSURE_FACTOR * scene.fluid.rho0 * scene.fluid.gravity * scene.tank.height

    @ti.func
    def flag(self, code, particle):
        if ti.atomic_add(self.health[2], 1) == 0:
            self.health[0] = code
            self.health[1] = particle

    @ti.func
    def choose_dt(self):
        ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
        for _ in range(1):
            speed = ti.sqrt(self.max_speed2[None])
            accel = ti.sqrt(self.max_accel2[None])
            dt = self.h / (self.phases.sound_speed_bound() + speed)  # Eq. 9.3
            if accel > 0.0:
                dt = ti.min(dt, ti.sqrt(self.h / accel))
            dt *= self.cfl
            if dt < self.min_dt:
                self.flag(DT_COLLAPSE, -1)
            if ti.static(self.coupled):  # the levels' common dt (sph/levels.py)
                self.dt_own[None] = dt
                dt = ti.min(dt, self.dt_cap[None])
                if self.dt_imposed[None] > 0.0:
                    dt = self.dt_imposed[None]
            if self.particles.ghost_count[None] > self.particles.ghost_capacity:
                self.flag(GHOST_OVERFLOW, -1)
            self.dt_field[None] = dt

    @ti.func
    def plate_boxes(self, plate_bottom, plate_speed, dt):
        """The plate before and after the step (keep_out_of_plate): checked against the box of
        the step's start only, a particle that stays within plate_speed dt under the face
        (riding with the plate) would sit inside the moved plate unseen until too deep."""
        lo_old, hi_old = self.fluid.plate_box_or_empty(plate_bottom)
        lo, hi = self.fluid.plate_box_or_empty(plate_bottom - plate_speed * dt)
        return lo_old, hi_old, lo, hi

    @ti.func
    def pressure_cap(self):
        """health.PRESSURE's bound for this step: from the largest fluid speed of state n."""
        speed = ti.max(self.pressure_cap_speed[None], ti.sqrt(self.max_speed2[None]))
        return self.acoustic.pressure_cap_per_speed[None] * speed + self.pressure_cap_static

    @ti.func
    def integrate(self, plate_bottom, plate_speed, euler_step):
        """Euler's or Verlet's step to state n+1 (Eq. 9.1, 9.2), then accept() checks and stores it."""
        p = self.particles
        dt = self.dt_field[None]
        lo_old, hi_old, lo, hi = self.plate_boxes(plate_bottom, plate_speed, dt)
        cap = self.pressure_cap()
        for i in range(p.n_fluid):
            if p.tag[i] == FLUID:
                u0 = p.velocity[i]
                a = p.acceleration[i]
                x, u1, rho = euler(p.position[i], u0, p.density[i], a, p.density_rate[i], dt)
                if ti.static(self.verlet):
                    if not euler_step:  # x as Euler's; u and rho leap from state n-1
                        u1, rho = verlet_leap(self.velocity_prev[i], self.density_prev[i], a,
                                              p.density_rate[i], dt)
                    self.velocity_prev[i] = u0
                    self.density_prev[i] = p.density[i]
                self.accept(i, p.position[i], x, u1, rho, lo_old, hi_old, lo, hi, plate_speed, cap)

    @ti.func
    def predict(self):
        """The symplectic scheme's first stage: keep state n, advance to n + 1/2 (Eq. 9.4)."""
        p = self.particles
        half = 0.5 * self.dt_field[None]
        for i in range(p.n_fluid):
            if p.tag[i] == FLUID:
                self.position_n[i] = p.position[i]
                self.velocity_n[i] = p.velocity[i]
                self.density_n[i] = p.density[i]
                x, u, rho = symplectic_predict(p.position[i], p.velocity[i], p.density[i],
                                               p.acceleration[i], p.density_rate[i], half)
                rho = self.phases.floor_density(i, rho)
                p.position[i] = x
                p.velocity[i] = u
                p.density[i] = rho

    @ti.func
    def predict_lagged(self):
        """The lagged scheme's first stage (Eq. 9.5): dt (Eq. 9.3) from |u^n| and the carried
        |a^{n-1/2}|, keep state n, advance to n + 1/2 with the carried rates."""
        p = self.particles
        for i in range(p.n_fluid):
            if p.tag[i] == FLUID:
                u, a = p.velocity[i], p.acceleration[i]
                speed2, accel2 = u.dot(u), a.dot(a)
                if speed2 > self.max_speed2[None]:  # read first: few particles raise them
                    ti.atomic_max(self.max_speed2[None], speed2)
                if accel2 > self.max_accel2[None]:
                    ti.atomic_max(self.max_accel2[None], accel2)
        self.choose_dt()
        self.predict()  # Eq. 9.4's predictor, with the carried rates in acceleration and density_rate

    @ti.func
    def correct(self, plate_bottom, plate_speed):
        """The symplectic scheme's second stage: state n+1 from state n and the rates at n + 1/2
        (Eq. 9.4), then accept() checks and stores it."""
        p = self.particles
        dt = self.dt_field[None]
        lo_old, hi_old, lo, hi = self.plate_boxes(plate_bottom, plate_speed, dt)
        cap = self.pressure_cap()
        for i in range(p.n_fluid):
            if p.tag[i] == FLUID:
                x, u1, rho = symplectic_correct(self.position_n[i], self.velocity_n[i], self.density_n[i],
                                                p.density[i], p.acceleration[i], p.density_rate[i], dt)
                self.accept(i, self.position_n[i], x, u1, rho, lo_old, hi_old, lo, hi, plate_speed, cap)

    @ti.func
    def accept(self, i, x_old, x, u1, rho, lo_old, hi_old, lo, hi, plate_speed, cap):
        """Particle i's new state, after the cavitation floor and the health checks (§13): kept
        out of the walls and the plate, retired above the domain, stored."""
        p = self.particles
        rho = self.phases.floor_density(i, rho)  # Eq. 10.1
        finite = rho == rho and ti.abs(rho) < 1e30
        for a in ti.static(range(self.dim)):
            finite = finite and x[a] == x[a] and ti.abs(x[a]) < 1e30 and u1[a] == u1[a]
        if not finite:
            self.flag(NOT_FINITE, i)
        elif self.phases.density_out_of_band(i, rho, self.max_density_deviation):
            self.flag(DENSITY, i)
        elif self.phases.particle_pressure(i, rho) > cap:
            self.flag(PRESSURE, i)
        else:
            x, u1, through = self.boundaries.keep_out_of_tank_walls(x, u1)
            if through:
                self.flag(THROUGH_WALL, i)
            if ti.static(self.has_plate):
                x, u1, entered = self.boundaries.keep_out_of_plate(x_old, x, u1, lo_old, hi_old, lo, hi, plate_speed)
                if entered:
                    self.flag(INSIDE_PLATE, i)
            if x[self.dim - 1] > self.domain_top:  # splash out of the domain: retire it
                p.tag[i] = RETIRED
                ti.atomic_add(p.retired_count[None], 1)
                self.health[3] = 1  # the lists still hold it: rebuild them
        moved = x - self.position_at_build[i]
        drift2 = moved.dot(moved)
        if drift2 > self.max_drift2[None]:  # read first: few particles raise it
            ti.atomic_max(self.max_drift2[None], drift2)
        p.velocity[i] = u1
        p.position[i] = x
        p.density[i] = rho
