"""Levels of resolution (resolution.levels, docs/physics.md §8.8): static overlapping levels
coupled through bands.

Level l is an ordinary single-resolution Simulation of its own scene (Scene.level_scene):
spacing dx 2^l, its own mass, smoothing length, grid and lists, and the lattice sites of its
LevelRegion only (Eq. 8.9): the finest holds the fine box R_0 and a band around it, each
coarser one its box R_l less the inside of the finer box, with a band on each side of every
level boundary. A particle that starts where its level computes (inside R_l, outside R_{l-1})
is its level's for the whole run; one that starts in the band (`LevelBand`) is stepped with
the level's rates and then, after every step, given the density and velocity that the
neighbouring level has at its position, by a first-order moving least-squares fit over that
level's fluid, mirror ghosts and symmetry images within its own 2h (Eq. 8.10). So every
particle that computes sees a whole support of its own mass and spacing: no pair mixes two
masses or two kernels, and one fluid with one rho0, c0 and gamma on every level leaves no
impedance jump for a wave to reflect from. No particle changes level, so the mass that
computes is exact. The scheme is the overlap coupling of adaptive particle refinement
(Barcarolo et al. 2014; Chiron et al. 2018) and DualSPHysics 5.4's variable resolution, with
no particle created or deleted: in an impact's tens of milliseconds the far field moves
millimetres, and the bands are wide enough to carry it.

Every level steps with one dt: the finest level's own (its h is the smallest), capped by the
coarser levels' own choices of the step before and imposed on them, so the levels' clocks,
Shepard filters and probe rows stay in step. A band particle the other level does not cover
(a volume sum below COVERED: spray over no water of that level) keeps its own state.

What a user reads is for the whole tank: the probes each from the level that computes at
their point (the plate's and its map from the finest), frames the particles of every level
(a band particle is "not active", and `level` gives each its level), counts and checkpoints
of every level in turn.
"""

import time

import numpy as np
import taichi as ti

from taichi_sph.sph.kernel import normalisation, w_numpy, wendland_w
from taichi_sph.sph.particles import FLUID, SYMMETRY_GHOST, TANK_GHOST
from taichi_sph.sph.solver import Simulation, StepInfo

# the Shepard volume (sum of m_j / rho_j W_ij, 1 inside the water, about 1/2 at a flat free
# surface) below which a band particle counts as not covered by the other level
COVERED = 0.2
WELL_POSED = 0.05


def second_moment(dim: int) -> float:
    """c2 = integral of W(r) (x / h)^2 over the plane or space, the Wendland kernel's second
    moment along one axis for h = 1: (1/d) integral of W(r) r^2 S_d r^(d-1) dr, S_d the
    sphere's surface, by the midpoint rule."""
    step = 1e-4
    r = np.arange(step / 2, 2.0, step)
    surface = 2 * np.pi * r if dim == 2 else 4 * np.pi * r ** 2
    return float(np.sum(w_numpy(r, dim, 1.0) * r ** 2 * surface) * step / dim)


def fit_numpy(x, positions, densities, velocities, mass: float, h: float):
    """numpy twin of LevelBand.sample (Eq. 8.10) at point x over the given particles: (volume
    sum, density, velocity)."""
    dim = len(x)
    r = positions - x
    q = np.linalg.norm(r, axis=1) / h
    vw = mass / densities * w_numpy(q, dim, h) * (q < 2.0)
    b = np.concatenate([np.ones((len(r), 1)), r / h], axis=1)
    moments = (vw[:, None, None] * b[:, :, None] * b[:, None, :]).sum(axis=0)
    volume = moments[0, 0]
    fit_rho = (vw[:, None] * b * densities[:, None]).sum(axis=0)
    fit_u = (vw[:, None, None] * b[:, :, None] * velocities[:, None, :]).sum(axis=0)
    if volume <= 0:
        return 0.0, 0.0, np.zeros(dim)
    rho, u = fit_rho[0] / volume, fit_u[0] / volume
    if np.linalg.det(moments / volume) > WELL_POSED * second_moment(dim) ** dim:
        first = np.linalg.inv(moments)[0]
        rho, u = first @ fit_rho, first @ fit_u
    return float(volume), float(rho), u


@ti.func
def inside(x, lo: ti.template(), hi: ti.template()):
    """Is point x inside the box [lo, hi] (compile-time corners)?"""
    result = True
    for a in ti.static(range(len(lo))):
        result = result and lo[a] <= x[a] <= hi[a]
    return result


@ti.data_oriented
class LevelBand:
    """The band of one level: where it does not compute, its particles take density and
    velocity from the finer level (inside the finer box) or the coarser one (outside its own box)."""

    def __init__(self, sim: Simulation, finer: Simulation | None, coarser: Simulation | None):
        region = sim.scene.level_region
        self.sim, self.finer, self.coarser = sim, finer, coarser
        p = sim.particles
        self.box = tuple(tuple(float(v) for v in b) for b in region.box)
        self.inner = None if region.inner is None else tuple(tuple(float(v) for v in b) for b in region.inner)
        self.has_inner, self.has_coarser = region.inner is not None, coarser is not None
        # the first-order fit is taken where the normalised moments' determinant is above this
        # share of its value inside the water (second moments c2 per axis): a half-space of
        # neighbours (a wall, a free surface) keeps about half of it
        self.well_posed = WELL_POSED * second_moment(sim.scene.dim) ** sim.scene.dim
        # a particle's part is its lattice site's: 1 in the band, 0 where the level computes; it
        # keeps it as it moves (Lagrangian), so no particle changes level and the mass that
        # computes is exact
        self.band = ti.field(ti.i32, p.n_fluid)
        self.band_np = (~region.computes(sim.scene.fluid_lattice())).astype(np.int32)
        self.band.from_numpy(self.band_np)
        self.covered = ti.field(ti.i32, p.n_fluid)  # 1: took the other level's state at the last step
        self.new_density = ti.field(p.real, p.n_fluid)
        self.new_velocity = ti.Vector.field(p.dim, p.real, p.n_fluid)

    @ti.func
    def computes(self, x):
        """Does this level compute at x: inside its box, outside the finer level's? (Eq. 8.9)"""
        result = inside(x, self.box[0], self.box[1])
        if ti.static(self.has_inner):
            result = result and not inside(x, self.inner[0], self.inner[1])
        return result

    @ti.func
    def sample(self, source: ti.template(), x):
        """The source level's fit at x (Eq. 8.10): its volume sum, and density and velocity by a
        moving least-squares fit of first order (exact for a linear field, so a hydrostatic
        gradient or a free surface beside the point biases nothing), or where the neighbours
        are too one-sided for one, their Shepard mean. Its fluid as it is now (after the step);
        its tank ghosts and symmetry images as they were at the step's start (their density
        lives only in the sorted order)."""
        p, grid = source.particles, source.grid
        d = ti.static(p.dim)
        h = ti.static(source.scene.h)
        a_d = ti.static(normalisation(source.scene.dim, source.scene.h))
        mass = ti.static(source.scene.particle_mass)
        support2 = ti.static((2.0 * source.scene.h) ** 2)
        moments = ti.Matrix.zero(p.real, d + 1, d + 1)  # sum of V_j W_ij b b^T, b = (1, (x_j - x) / h)
        fit_rho = ti.Vector.zero(p.real, d + 1)  # sum of V_j W_ij b rho_j
        fit_u = ti.Matrix.zero(p.real, d + 1, d)  # sum of V_j W_ij b u_j^T
        base = grid.cell_coord(x)
        for row in range(grid.n_rows):
            span = grid.row_range(base, row)
            for k in range(span[0], span[1]):
                j = grid.sorted_id[k]
                tag = p.tag[j]
                if tag == FLUID or tag == TANK_GHOST or tag == SYMMETRY_GHOST:
                    x_j, u_j, rho_j = p.position[j], p.velocity[j], p.density_s[k]
                    if tag == FLUID:
                        rho_j = p.density[j]
                    r = x_j - x
                    r2 = r.dot(r)
                    if r2 < support2:
                        vw = mass / rho_j * wendland_w(ti.sqrt(r2) / h, a_d)
                        b = ti.Vector.zero(p.real, d + 1)
                        b[0] = 1.0
                        for a in ti.static(range(d)):
                            b[a + 1] = r[a] / h
                        moments += vw * b.outer_product(b)
                        fit_rho += vw * rho_j * b
                        fit_u += vw * b.outer_product(u_j)
        volume = moments[0, 0]
        rho = 0.0
        u = ti.Vector.zero(p.real, d)
        if volume > 0.0:
            rho = fit_rho[0] / volume  # Shepard's mean
            for a in ti.static(range(d)):
                u[a] = fit_u[0, a] / volume
            if (moments / volume).determinant() > self.well_posed:
                inverse = moments.inverse()
                first = ti.Vector([inverse[0, q] for q in ti.static(range(d + 1))])
                rho = first.dot(fit_rho)
                for a in ti.static(range(d)):
                    u[a] = first.dot(ti.Vector([fit_u[q, a] for q in ti.static(range(d + 1))]))
        return volume, rho, u

    @ti.func
    def interpolate(self):
        """Each band particle's new density and velocity from the other level (Eq. 8.10): the
        finer's inside the finer box, else the coarser's; `covered` where that level has water."""
        p = self.sim.particles
        for i in range(p.n_fluid):
            covered = 0
            if self.band[i] and p.tag[i] == FLUID:
                x = p.position[i]
                volume, rho, u = 0.0, 0.0, ti.Vector.zero(p.real, p.dim)
                if ti.static(self.has_inner):
                    if inside(x, self.inner[0], self.inner[1]) or ti.static(not self.has_coarser):
                        volume, rho, u = self.sample(self.finer, x)
                    else:
                        if ti.static(self.has_coarser):
                            volume, rho, u = self.sample(self.coarser, x)
                else:
                    volume, rho, u = self.sample(self.coarser, x)
                if volume >= COVERED:
                    covered = 1
                    self.new_density[i] = rho
                    self.new_velocity[i] = u
            self.covered[i] = covered

    @ti.func
    def apply(self):
        p = self.sim.particles
        for i in range(p.n_fluid):
            if self.covered[i]:
                p.density[i] = self.new_density[i]
                p.velocity[i] = self.new_velocity[i]


class _Particles:
    """What the runner and the recorder read of the particles: every level's together."""

    def __init__(self, sims):
        self.n_fluid = sum(s.particles.n_fluid for s in sims)
        self.ghost_capacity = sum(s.particles.ghost_capacity for s in sims)


class _Probes:
    """Every probe of the scene, each read from the level that computes at its point (the
    plate's and the plate map from the finest), in the scene's order."""

    def __init__(self, scene, sims):
        self.sims = sims
        self.names = tuple(p.name for p in scene.probes)
        self.n = len(self.names)
        self.chunk = sims[0].probes.chunk
        self.map_points = sims[0].probes.map_points
        self.source = []  # (level, column) of each named probe
        for name in self.names:
            level = next(lv for lv, s in enumerate(sims) if name in s.probes.names)
            self.source.append((level, sims[level].probes.names.index(name)))

    def locations(self, plate_bottom: float) -> np.ndarray:
        where = [s.probes.locations(plate_bottom) for s in self.sims]
        return np.array([where[lv][k] for lv, k in self.source]).reshape(self.n, self.sims[0].dim)


@ti.data_oriented
class LevelledSimulation:
    """A scene with resolution.levels > 1: one Simulation per level, stepped together and
    coupled through their bands after every step; the face of a Simulation that the runner,
    the recorder and the API read."""

    def __init__(self, scene, **options):
        self.scene = scene
        self.sims = [Simulation(scene.level_scene(level), **options) for level in range(scene.levels)]
        for s in self.sims[1:]:  # the coarser levels have no plate; their pressure check has its speed
            s.stepper.pressure_cap_speed[None] = scene.largest_plate_speed
        self.backend = self.sims[0].backend
        self.dim = scene.dim
        self.np_real = self.sims[0].np_real
        self.particles = _Particles(self.sims)
        self.probes = _Probes(scene, self.sims)
        n = len(self.sims)
        self.bands = [LevelBand(s, self.sims[lv - 1] if lv > 0 else None, self.sims[lv + 1] if lv + 1 < n else None)
                      for lv, s in enumerate(self.sims)]
        self.fluid = self.sims[0].fluid  # the finest level's water (the plate's pictures)

    # -- the clock, shared by every level ---------------------------------------------------
    @property
    def time(self) -> float:
        return self.sims[0].time

    @property
    def step_count(self) -> int:
        return self.sims[0].step_count

    @property
    def probe_rows(self) -> int:
        return self.sims[0].probe_rows

    @property
    def shepard_every(self) -> int:
        return self.sims[0].shepard_every

    def shepard_due(self) -> bool:
        return self.sims[0].shepard_due()

    def plate_motion(self, t: float):
        return self.sims[0].plate_motion(t)

    def step(self, timer=None) -> StepInfo:
        """Every level one step with the same dt, then the bands from the levels' new states."""
        finest, coarser = self.sims[0], self.sims[1:]
        finest.stepper.dt_cap[None] = min([float(s.stepper.dt_own[None]) or 1.0e30 for s in coarser])
        info = finest.step(timer)
        for s in coarser:
            s.stepper.dt_imposed[None] = info.dt
            s.step(timer)
        start = time.perf_counter()
        self._couple()
        if timer is not None:
            ti.sync()
            timer("levels", time.perf_counter() - start)
        return info

    @ti.kernel
    def _couple(self):
        """Every band's fit from the levels' new states, then every band given it (one launch)."""
        for q in ti.static(range(len(self.bands))):
            self.bands[q].interpolate()
        for q in ti.static(range(len(self.bands))):
            self.bands[q].apply()

    def run(self, until: float) -> None:
        while self.time < until:
            self.step()

    # -- what is read -------------------------------------------------------------------------
    def take_probe_rows(self) -> tuple[np.ndarray, np.ndarray]:
        parts = [s.take_probe_rows() for s in self.sims]
        times = parts[0][0]
        values = np.zeros((len(times), self.probes.n))
        for k, (level, column) in enumerate(self.probes.source):
            values[:, k] = parts[level][1][:, column]
        return times, values

    def take_plate_maps(self):
        return self.sims[0].take_plate_maps()

    def frame(self) -> dict[str, np.ndarray]:
        """Every level's frame in turn (finest first); a band particle is not active; `level`
        is each particle's level."""
        parts = []
        for level, (s, band) in enumerate(zip(self.sims, self.bands)):
            f = s.frame()
            copies = len(f["position"]) // s.particles.n_fluid
            f["active"] = (f["active"] * np.tile(1 - band.band_np, copies)).astype(np.uint8)
            f["level"] = np.full(len(f["position"]), level, dtype=np.uint8)
            parts.append(f)
        return {k: np.concatenate([f[k] for f in parts]) for k in parts[0]}

    def state(self) -> dict[str, np.ndarray]:
        """Every level's state (Simulation.state) in turn: the arrays joined, finest first; the
        lists' build state only when every level has it."""
        states = [s.state() for s in self.sims]
        keys = [k for k in states[0] if all(k in st for st in states) and k != "bottom_at_build"]
        out = {k: np.concatenate([st[k] for st in states]) for k in keys}
        if all("bottom_at_build" in st for st in states):
            out["bottom_at_build"] = np.array([float(st["bottom_at_build"]) for st in states])
        if "position_at_build" not in out:
            out.pop("bottom_at_build", None)
        return out

    def set_state(self, position, velocity, density, tag, time: float, step: int, velocity_prev=None,
                  density_prev=None, position_at_build=None, bottom_at_build=None) -> None:
        start = 0
        for level, s in enumerate(self.sims):
            end = start + s.particles.n_fluid
            part = slice(start, end)
            s.set_state(position[part], velocity[part], density[part], tag[part], time=time, step=step,
                        velocity_prev=None if velocity_prev is None else velocity_prev[part],
                        density_prev=None if density_prev is None else density_prev[part],
                        position_at_build=None if position_at_build is None else position_at_build[part],
                        bottom_at_build=None if bottom_at_build is None else np.atleast_1d(bottom_at_build)[level])
            start = end

    def reset(self) -> None:
        for s in self.sims:
            s.reset()

    def counts(self) -> dict[str, int]:
        per = [s.counts() for s in self.sims]
        return {k: sum(c[k] for c in per) for k in per[0]}

    def level_counts(self) -> list[dict[str, float]]:
        """Per level: its particles, those that compute now, those in its band, and the mass of those that compute."""
        rows = []
        for s, band in zip(self.sims, self.bands):
            tag = s.particles.tag.to_numpy()[: s.particles.n_fluid]
            in_band = band.band_np.astype(bool)
            computing = (tag == FLUID) & ~in_band
            rows.append(dict(dx=s.scene.resolution.dx, particles=s.particles.n_fluid, computing=int(computing.sum()),
                             band=int(in_band.sum()), covered=int(band.covered.to_numpy().sum()),
                             mass=float(computing.sum()) * s.scene.particle_mass))
        return rows

    def memory_bytes(self) -> int:
        return sum(s.memory_bytes() for s in self.sims)

    @property
    def list_builds(self) -> int:
        """The finest level's neighbour-list builds (the plate moves there: it sets the pace)."""
        return self.sims[0].list_builds

    def mean_neighbours(self) -> float:
        """Every level's mean neighbours, weighted by its particles."""
        return sum(s.mean_neighbours() * s.particles.n_fluid for s in self.sims) / self.particles.n_fluid


def simulation(scene, **options):
    """The Simulation of a scene: one level, or a LevelledSimulation of resolution.levels."""
    return LevelledSimulation(scene, **options) if scene.levels > 1 else Simulation(scene, **options)


def finest(sim):
    """The Simulation a picture draws: a LevelledSimulation's finest level (the plate's), else sim itself."""
    return sim.sims[0] if isinstance(sim, LevelledSimulation) else sim
