"""One WCSPH step, and the Simulation that owns the state.

A step, all on the device in one kernel launch (no Python between the passes, passes.py):

    move ghosts -> gather -> [Shepard filter, every N steps] -> rates
                -> probes -> time step -> integrate (+ blow-up checks, + how far particles moved)

The gather, the filter and the rates are the bodies' passes: the water's (fluid.FluidModel),
and the air's where the scene has one (air.AirPhase, which joins the water's gather and takes
over its filter and rates with sweeps of both phases); the rest are the Simulation's own.

preceded, when the neighbour lists are due, by a second launch that rebuilds them:

    choose ghosts -> neighbour grid (cell sort) -> gather -> lists of the pairs within 2h + skin

The lists are due when 2 (largest particle displacement + plate displacement since the
build) reaches the skin (neighbours.NeighbourLists), when a particle has retired, or after a
state was loaded without the build it was stepped with. The build is a function of the
state it was made from, so a checkpoint carries that state (`position_at_build`, the
plate's height then) and a resumed run rebuilds the very same lists: runs on cpu still
resume to the bit.

Time stepping (integrators.py, docs/physics.md §9): the seed's Euler step, or as an option
(time.scheme = "verlet") Monaghan's Verlet leapfrog at the same one neighbour sweep per step,
with an Euler step every verlet_euler_every steps and at the first, which keeps its two
interleaved sequences from drifting apart; dt = C min(h / (c0 + max|u|), sqrt(h / max|a|)).
The health checks (health.py) run inside the step and stop the run with a BlowUp.

The host keeps the simulated time in float64 and hands the plate's height and speed, exact
functions of time (scene.Scene.plate_bottom), to each step; it reads back dt and the health
flags, one small transfer per step, and the probe buffer once per chunk of steps.
"""


import math
import time
from dataclasses import dataclass

import numpy as np
import taichi as ti

from taichi_sph.platform import backend
from taichi_sph.sph import passes
from taichi_sph.sph.air import AirPhase
from taichi_sph.sph.boundary import Boundaries
from taichi_sph.sph.fluid import SCHEDULES, FluidModel
from taichi_sph.sph.health import (  # noqa: F401  (BlowUp and the codes are part of the solver's face)
    DENSITY,
    DT_COLLAPSE,
    GHOST_OVERFLOW,
    INSIDE_PLATE,
    LIST_OVERFLOW,
    NOT_FINITE,
    OK,
    PRESSURE,
    PRESSURE_FACTOR,
    PROBLEMS,
    THROUGH_WALL,
    BlowUp,
)
from taichi_sph.sph.integrators import TimeStepper
from taichi_sph.sph.neighbours import NeighbourGrid, NeighbourLists
from taichi_sph.sph.particles import FLUID, RETIRED, Particles, key_stride
from taichi_sph.sph.passes import LAGGED_PASSES, PRIME_PASSES, STEP_PASSES, SYMPLECTIC_PASSES  # noqa: F401
from taichi_sph.sph.probes import ProbeSet

# the neighbour lists' pool, in the lattice's neighbours within 2h + skin a row (see Simulation)
WATER_CROWDING = 1.15
WATER_CROWDING_GPU = 1.4

# the step's status array: the health field's four values, then dt and the largest squared
# drift (floats: a particle index is exact in f32 up to 2^24, 16.7 million)
STATUS_CODE, STATUS_PARTICLE, STATUS_FLAGS, STATUS_RETIRED, STATUS_DT, STATUS_DRIFT2 = range(6)
STATUS_SIZE = 6


def body_types(scene) -> tuple[type, ...]:
    """The scene's bodies, in slot order (passes.py): the water, then the air where it has one."""
    return (FluidModel,) if scene.air is None else (FluidModel, AirPhase)


def initial_state(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and densities of every fluid slot at t = 0, body after body."""
    parts = [body.initial_state(scene) for body in body_types(scene)]
    return tuple(np.concatenate([part[q] for part in parts]) for q in range(3))


def frame_pressure(scene, density: np.ndarray) -> np.ndarray:
    """Gauge pressure of every fluid slot from its body's equation of state."""
    parts, start = [], 0
    for body in body_types(scene):
        end = start + body.slot_count(scene)
        parts.append(body.frame_pressure(scene, density[start:end]))
        start = end
    return np.concatenate(parts)


@dataclass
class StepInfo:
    dt: float


def ghost_capacity_for(scene) -> int:
    """Ghost slots to allocate: twice what the initial state needs at the tank (and at the
    symmetry planes, resolution.symmetry), plus the plate's faces swept by a full kernel
    support (for each subset of the planes: the twins' plate ghosts), plus slack; overflow
    stops the run."""
    pos = initial_state(scene)[0]
    support = 2 * scene.h
    low = scene.domain_low + (0.0,)
    near = np.zeros((len(pos), scene.dim), dtype=bool)
    for a in range(scene.dim):
        near[:, a] = pos[:, a] - low[a] < support
        if a < scene.dim - 1:
            near[:, a] |= scene.tank_extent[a] - pos[:, a] < support
    tank = int(np.sum(2 ** near.sum(axis=1) - 1))
    plate = 0
    if scene.plate is not None:
        half = np.array(scene.plate_half_size)
        layers = math.ceil(support / scene.resolution.dx) + 1
        for a in range(scene.dim):
            face = np.prod([2 * half[b] / scene.resolution.dx + 2 for b in range(scene.dim) if b != a])
            plate += 2 * int(face) * layers
    plate *= 2 ** len(scene.symmetry_axes)
    return 2 * tank + 2 * plate + 1024


def mirror_frame(scene, frame: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A frame of the computed part of a symmetric scene (resolution.symmetry) as the whole
    tank's: its rows, then for each non-empty subset of the mirror planes (in the order of
    the subsets' bits, x first) the rows mirrored in those planes (position reflected, the
    normal velocity negated, the rest copied): 2 or 4 times the rows, the whole scene's count."""
    axes, low = scene.symmetry_axes, scene.domain_low
    parts = {k: [v] for k, v in frame.items()}
    for sub in range(1, 2 ** len(axes)):
        position, velocity = frame["position"].copy(), frame["velocity"].copy()
        for b, a in enumerate(axes):
            if (sub >> b) & 1:
                position[:, a] = 2 * low[a] - position[:, a]
                velocity[:, a] = -velocity[:, a]
        for k, v in frame.items():
            parts[k].append(position if k == "position" else velocity if k == "velocity" else v)
    return {k: np.concatenate(v) for k, v in parts.items()}


@ti.data_oriented
class Simulation:
    """A scene's particles, boundaries and probes on the current Taichi backend.

    `step()` advances one time step; `run(until)` many. Call backend.init() first.
    """

    def __init__(self, scene, ghost_capacity: int | None = None, grid_reach: int = 2, schedule: str | None = None,
                 packed: bool | None = None):
        self.backend = backend.current()
        self.scene = scene
        self.dim = scene.dim
        self.real = ti.f32 if self.backend.fp == 32 else ti.f64
        self.np_real = np.float32 if self.backend.fp == 32 else np.float64

        cap = ghost_capacity if ghost_capacity is not None else ghost_capacity_for(scene)
        # the sorted attributes as one record per slot on a CPU, an array each on a GPU (particles.py)
        packed = not self.backend.is_gpu if packed is None else packed
        self.particles = Particles(scene.dim, scene.n_fluid, cap, self.real, packed=packed)
        support = 2.0 * scene.h
        self.skin = scene.skin
        lower = tuple(low - support for low in scene.domain_low) + (-support,)  # the computed part of the tank
        upper = tuple(e + support for e in scene.tank_extent) + (scene.tank.height + support,)
        # cells span the lists' reach, so point queries (probes, the renderer) between builds
        # still find every particle within 2h among the cells binned at the build
        self.grid = NeighbourGrid(lower, upper, support + self.skin, self.particles.capacity, reach=grid_reach)
        # the lists' pool, in neighbours of the lattice within 2h + skin a row on average
        # (NeighbourLists): plate3d's rows average 0.9 of them at most through the impact, its
        # longest 1.56; a GPU's slices of 32 rows are padded to their longest row, hence more
        crowding = WATER_CROWDING_GPU if self.backend.is_gpu else WATER_CROWDING
        types = body_types(scene)
        crowding = max([crowding] + [body.crowding(scene) for body in types[1:]])  # a further phase's own
        self.lists = NeighbourLists(self.grid, support + self.skin, scene.resolution.dx, self.particles.capacity,
                                    self.particles.n_fluid, column_major=self.backend.is_gpu, crowding=crowding)
        self.boundaries = Boundaries(scene, self.particles)
        # each pair once on a CPU, where threads are few and float atomics dear; each pair
        # from both sides on a GPU, where one thread per particle needs no coordination
        schedules = [s for s in SCHEDULES if all(s in body.schedules for body in types)]
        if schedule is None:
            schedule = "full" if self.backend.is_gpu or "striped" not in schedules else "striped"
        elif schedule not in schedules:
            raise ValueError(f"schedule = {schedule!r}: this scene's bodies sweep with {', '.join(schedules)}")
        # the bodies (passes.py): the water, and each further phase with its relations to those before it
        self.fluid = FluidModel(scene, self.particles, self.grid, self.lists, self.boundaries, schedule)
        self.bodies = (self.fluid,) + tuple(body(scene, self.fluid) for body in types[1:])
        # what the integrators, probes and pictures ask of a particle's phase: the last body
        # answers for its own phase and for those before it
        self.phases = self.bodies[-1]
        self.probes = ProbeSet.named(scene, self.phases)

        # what the host reads after each step, written by the step kernel into a host array
        # (one transfer, not one per value): the health, dt and the largest squared drift
        self._status = np.zeros(STATUS_SIZE, dtype=self.np_real)
        # the neighbour lists' build: fluid positions and plate height then, and since then
        # the largest squared displacement of a fluid particle (from each step's integrate)
        self.position_at_build = ti.Vector.field(scene.dim, self.real, self.particles.n_fluid)
        self.max_drift2 = ti.field(self.real, ())
        # the time step, the integrators' updates and the health checks of the new state
        self.stepper = TimeStepper(scene, self.particles, self.fluid, self.phases, self.boundaries,
                                   self.position_at_build, self.max_drift2)
        # the stepper's fields the step's other passes and the host read
        self.max_speed2, self.max_accel2 = self.stepper.max_speed2, self.stepper.max_accel2
        self.dt_field, self.health = self.stepper.dt_field, self.stepper.health
        self.bottom_at_build = 0.0
        self.drift = 0.0
        self.lists_valid = False
        self.list_builds = 0  # since the last reset / set_state

        self.verlet = self.stepper.verlet
        self.symplectic = self.stepper.symplectic
        self.lagged = self.stepper.lagged
        roles = SYMPLECTIC_PASSES if self.symplectic else LAGGED_PASSES if self.lagged else STEP_PASSES
        core = dict(ghosts=self.ghosts_pass, ghosts2=self.ghosts2_pass, probes=self.probes_pass,
                    probes2=self.probes2_pass, integrate=self.integrate_pass, predict=self.predict_pass,
                    predict1=self.predict1_pass, correct=self.correct_pass)
        self.passes = passes.build(roles, core, self.bodies)  # the step, in order
        self.prime_passes = passes.build(PRIME_PASSES, core, self.bodies)  # the lagged scheme's first sweep
        self.gather_passes = passes.build(("gather",), core, self.bodies)  # the list build's and the renderer's
        self.pass_names = tuple(p.name for p in self.passes)
        self.verlet_euler_every = scene.time.verlet_euler_every
        self.has_plate = scene.plate is not None
        self.shepard_every = scene.time.shepard_every

        self.time = 0.0
        self.step_count = 0
        self.probe_rows = 0  # rows filled in the probe buffer since the last flush
        self.probe_times: list[float] = []
        self.probe_steps: list[int] = []  # not step_count - rows: a failing step writes a row but does not count
        self.map_every = scene.output.plate_map_every
        self.map_shape = tuple(scene.output.plate_map)
        self._maps: list[tuple[float, int, np.ndarray]] = []  # (time, step, map) not yet taken
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """The scene's initial state, each body's (initial_state): the lattice with hydrostatic
        densities, the water at rest or at fluid.initial_speed, the air (if any) at rest."""
        pos, velocity, rho = initial_state(self.scene)
        self.set_state(pos, velocity, rho, np.full(len(pos), FLUID, dtype=np.int32), time=0.0, step=0)

    def set_state(self, position, velocity, density, tag, time: float, step: int,
                  velocity_prev=None, density_prev=None, position_at_build=None, bottom_at_build=None) -> None:
        """Load a fluid state; the Verlet scheme's state n-1 defaults to state n (its next step
        is then an Euler step whatever the step number). For the lagged scheme (Eq. 9.5)
        velocity_prev and density_prev are its carried rates a^{n-1/2}, (d rho/dt)^{n-1/2}, as
        state() gives them; without them its next step is primed by a sweep at state n
        (restart_verlet stands for both schemes' "no earlier state"). With the neighbour lists' build state
        (from `state()`), the lists are rebuilt as they were; without it, at the next step."""
        self._load(position if position_at_build is None else position_at_build, velocity, density, tag)
        if position_at_build is not None:  # the lists as they were built, then the state now
            self.bottom_at_build = float(bottom_at_build)
            self._build_lists(self.bottom_at_build, 0.0, 0.0)  # the lists depend on the plate's height only
            self._move_fluid(np.asarray(position, dtype=self.np_real))
        self.lists_valid = position_at_build is not None
        if self.lists_valid:
            self._measure_drift()
            self.drift = math.sqrt(float(self.max_drift2[None]))
        self.list_builds = 0
        self.health.from_numpy(np.zeros(4, dtype=np.int32))
        self.time = float(time)
        self.step_count = int(step)
        self.restart_verlet = velocity_prev is None
        if self.lagged and velocity_prev is not None:  # the carried rates (state(), Eq. 9.5)
            self.particles.acceleration.from_numpy(np.asarray(velocity_prev, dtype=self.np_real))
            self.particles.density_rate.from_numpy(np.asarray(density_prev, dtype=self.np_real))
        if self.verlet:
            self.stepper.velocity_prev.from_numpy(np.asarray(velocity if velocity_prev is None else velocity_prev,
                                                     dtype=self.np_real))
            self.stepper.density_prev.from_numpy(np.asarray(density if density_prev is None else density_prev,
                                                    dtype=self.np_real))
        self.probe_rows = 0
        self.probe_times = []
        self.probe_steps = []
        self._maps = []

    @ti.kernel
    def _move_fluid(self, position: ti.types.ndarray()):
        """Fluid positions from an (n_fluid, dim) array; the ghost slots are left as they are."""
        for i in range(self.particles.n_fluid):
            for a in ti.static(range(self.dim)):
                self.particles.position[i][a] = position[i, a]

    def _load(self, position, velocity, density, tag) -> None:
        p = self.particles
        n, cap = p.n_fluid, p.capacity
        full = np.zeros((cap, self.dim), dtype=self.np_real)
        full[:n] = position
        p.position.from_numpy(full)
        full[:] = 0
        full[:n] = velocity
        p.velocity.from_numpy(full)
        p.density.from_numpy(np.asarray(density, dtype=self.np_real))
        tags = np.full(cap, RETIRED, dtype=np.int32)
        tags[:n] = tag
        p.tag.from_numpy(tags)
        ids = np.arange(cap, dtype=np.int32)
        p.source.from_numpy(ids)
        p.key.from_numpy(ids * key_stride(self.dim, len(self.scene.symmetry_axes)))
        p.retired_count[None] = int(np.sum(np.asarray(tag) == RETIRED))

    def state(self) -> dict[str, np.ndarray]:
        """Fluid state in slot order (what a checkpoint must hold to resume bit for bit)."""
        p = self.particles
        n = p.n_fluid
        state = dict(position=p.position.to_numpy()[:n], velocity=p.velocity.to_numpy()[:n],
                     density=p.density.to_numpy(), tag=p.tag.to_numpy()[:n])
        if self.verlet and not self.restart_verlet:
            state.update(velocity_prev=self.stepper.velocity_prev.to_numpy(),
                         density_prev=self.stepper.density_prev.to_numpy())
        if self.lagged and not self.restart_verlet:
            # the lagged scheme's carried rates a^{n-1/2}, (d rho/dt)^{n-1/2} (Eq. 9.5), under the
            # checkpoint's names for a scheme's extra per-particle state (io/runner.py reads
            # velocity_prev and density_prev back): a vector and a scalar per particle
            state.update(velocity_prev=p.acceleration.to_numpy(), density_prev=p.density_rate.to_numpy())
        if self.lists_valid:
            state.update(position_at_build=self.position_at_build.to_numpy(),
                         bottom_at_build=np.array(self.bottom_at_build))
        return state

    def frame(self) -> dict[str, np.ndarray]:
        """Fluid particles for output: position, velocity, density, pressure (Pa gauge), active.
        With resolution.symmetry, the whole tank's: the computed particles, then their twins
        across each non-empty subset of the planes (mirror_frame)."""
        st = self.state()
        pressure = frame_pressure(self.scene, st["density"].astype(float))
        frame = dict(position=st["position"], velocity=st["velocity"], density=st["density"],
                     pressure=pressure.astype(self.np_real), active=(st["tag"] == FLUID).astype(np.uint8))
        if self.scene.symmetry_axes:
            frame = mirror_frame(self.scene, frame)
        return frame

    # -- the step ---------------------------------------------------------------------------
    @ti.func
    def prepare(self, plate_bottom, plate_speed, plate_accel):
        """Ghosts moved to the current state and every slot gathered into the sorted order
        (shared by the step and the renderer); the lists must be valid."""
        self.boundaries.refresh_ghosts(plate_bottom, plate_speed, True)
        self.gather(plate_bottom, plate_speed, plate_accel)

    @ti.func
    def gather(self, plate_bottom, plate_speed, plate_accel):
        """Every slot into the sorted order, with its density and pressure: the bodies' gathers."""
        for q in ti.static(range(len(self.gather_passes))):
            self.gather_passes[q].run(plate_bottom, plate_speed, plate_accel, 0, 0, self.health)  # (no status)

    @ti.kernel
    def _measure_drift(self):
        """max_drift2 for the loaded state, as integrate computes it after a step."""
        ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
        for _ in range(1):
            self.max_drift2[None] = 0.0
        for i in range(self.particles.n_fluid):
            if self.particles.tag[i] == FLUID:
                moved = self.particles.position[i] - self.position_at_build[i]
                ti.atomic_max(self.max_drift2[None], moved.dot(moved))

    @ti.kernel
    def _build_lists(self, plate_bottom: float, plate_speed: float, plate_accel: float):
        """The ghost set, the cell sort and the neighbour lists for the current state."""
        p = self.particles
        self.boundaries.make_ghosts(plate_bottom, 0.5 * self.skin)
        self.boundaries.refresh_ghosts(plate_bottom, plate_speed, False)
        self.grid.build(p.position, p.tag, RETIRED, p.key, p.n_total())
        self.gather(plate_bottom, plate_speed, plate_accel)
        self.lists.build(p.position_s, p.tag_s, FLUID, p.n_total())
        for i in range(p.n_fluid):
            self.position_at_build[i] = p.position[i]
        ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
        for _ in range(1):
            self.max_drift2[None] = 0.0
            self.health[3] = 0

    @ti.func
    def write_status(self, status: ti.template()):
        ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
        for _ in range(1):
            for q in ti.static(range(4)):
                status[q] = self.health[q]
            status[STATUS_DT] = self.dt_field[None]
            status[STATUS_DRIFT2] = self.max_drift2[None]

    # the Simulation's own passes (passes.CORE_ROLES): run(plate_bottom, plate_speed,
    # plate_accel, probe_row, euler_step, status), as the bodies' passes
    @ti.func
    def start_maxima(self):
        """The step's largest speed, acceleration and drift start from zero."""
        ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
        for _ in range(1):
            self.max_speed2[None] = 0.0
            self.max_accel2[None] = 0.0
            self.max_drift2[None] = 0.0

    @ti.func
    def ghosts_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        """The ghosts moved with the state; also starts the step's maxima."""
        self.start_maxima()
        self.boundaries.refresh_ghosts(plate_bottom, plate_speed, True)

    @ti.func
    def ghosts2_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        """The ghosts moved with the half step's state and plate."""
        self.boundaries.refresh_ghosts(self.half_step_bottom(plate_bottom, plate_speed), plate_speed, True)

    @ti.func
    def probes_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        if ti.static(self.probes.n_points > 0):
            self.probes.sample(probe_row, plate_bottom)

    @ti.func
    def probes2_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        """The probes at the half step."""
        if ti.static(self.probes.n_points > 0):
            self.probes.sample(probe_row, self.half_step_bottom(plate_bottom, plate_speed))

    @ti.func
    def integrate_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        self.stepper.choose_dt()
        self.stepper.integrate(plate_bottom, plate_speed, euler_step)
        self.write_status(status)

    @ti.func
    def predict1_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        """The lagged scheme's predictor (Eq. 9.5); also starts the step's maxima."""
        self.start_maxima()
        self.stepper.predict_lagged()

    @ti.func
    def predict_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        self.stepper.choose_dt()
        self.stepper.predict()

    @ti.func
    def correct_pass(self, plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status: ti.template()):
        self.stepper.correct(plate_bottom, plate_speed)
        self.write_status(status)

    @ti.func
    def run_step_pass(self, step_pass: ti.template(), plate_bottom, plate_speed, plate_accel, probe_row, euler_step,
                      status: ti.template()):
        """One pass; a body's second-stage pass with the plate at the half step."""
        if ti.static(step_pass.half_step):
            step_pass.run(self.half_step_bottom(plate_bottom, plate_speed), plate_speed, plate_accel, probe_row,
                          euler_step, status)
        else:
            step_pass.run(plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status)

    @ti.func
    def half_step_bottom(self, plate_bottom, plate_speed):
        """The plate's bottom at t + dt/2 (at the step's speed: a velocity table's change within
        one step is left out)."""
        return plate_bottom - 0.5 * plate_speed * self.dt_field[None]

    @ti.kernel
    def _step(self, plate_bottom: float, plate_speed: float, plate_accel: float, probe_row: ti.i32,
              euler_step: ti.i32, shepard: ti.template(), status: ti.types.ndarray(ndim=1)):
        for q in ti.static(range(len(self.passes))):
            if ti.static(self.passes[q].phase != "shepard" or shepard):
                self.run_step_pass(self.passes[q], plate_bottom, plate_speed, plate_accel, probe_row, euler_step,
                                   status)

    @ti.kernel
    def _pass(self, q: ti.template(), plate_bottom: float, plate_speed: float, plate_accel: float,
              probe_row: ti.i32, euler_step: ti.i32, status: ti.types.ndarray(ndim=1)):
        """Pass q of the step as its own kernel, for the benchmark's time split."""
        self.run_step_pass(self.passes[q], plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status)

    @ti.kernel
    def _prime(self, plate_bottom: float, plate_speed: float, plate_accel: float, probe_row: ti.i32,
               status: ti.types.ndarray(ndim=1)):
        """PRIME_PASSES in one kernel: the rates at state n, for the lagged scheme's first predictor."""
        for q in ti.static(range(len(self.prime_passes))):
            self.run_step_pass(self.prime_passes[q], plate_bottom, plate_speed, plate_accel, probe_row, 0, status)

    def run_pass(self, name: str) -> None:
        """Run one of the step's passes (pass_names) alone on the current state, with the plate
        where the current time puts it (tests and diagnostics; prepare_sorted() first)."""
        if name not in self.pass_names:
            raise ValueError(f"pass {name!r}: expected one of {', '.join(self.pass_names)}")
        bottom, speed, accel = self.plate_motion(self.time)
        self._pass(self.pass_names.index(name), bottom, speed, accel, self.probe_rows, 0, self._status)

    @ti.kernel
    def _prepare(self, plate_bottom: float, plate_speed: float, plate_accel: float):
        self.prepare(plate_bottom, plate_speed, plate_accel)

    def _run_phases(self, bottom, speed, accel, row, euler_step, shepard, timer) -> None:
        """One step as separate kernels, each timed with a device sync: timer(name, seconds)."""
        for q, step_pass in enumerate(self.passes):
            if step_pass.phase != "shepard" or shepard:
                start = time.perf_counter()
                self._pass(q, bottom, speed, accel, row, euler_step, self._status)
                ti.sync()
                timer(step_pass.phase, time.perf_counter() - start)

    @ti.kernel
    def _count_pairs(self, plate_bottom: float) -> ti.i64:
        return self.fluid.count_pairs(plate_bottom)

    def mean_neighbours(self) -> float:
        """Mean number of visible neighbours (fluid and ghost) within 2h per fluid particle."""
        self.prepare_sorted()
        active = self.particles.n_fluid - int(self.particles.retired_count[None])
        return float(self._count_pairs(self.plate_motion(self.time)[0])) / max(active, 1)

    def plate_motion(self, t: float) -> tuple[float, float, float]:
        """(bottom height, downward speed, downward acceleration) of the plate at time t."""
        s = self.scene
        if s.plate is None:
            return 0.0, 0.0, 0.0
        accel = 0.0
        if s.velocity_table is not None:
            eps = 1e-7
            accel = (s.plate_velocity(t + eps) - s.plate_velocity(max(t - eps, 0.0))) / (t + eps - max(t - eps, 0.0))
        return s.plate_bottom(t), s.plate_velocity(t), accel

    def lists_due(self, plate_bottom: float) -> bool:
        """Could a pair within 2h be missing from the lists now? (see NeighbourLists)"""
        return not self.lists_valid or 2.0 * (self.drift + abs(plate_bottom - self.bottom_at_build)) >= self.skin

    def ensure_lists(self, bottom: float, speed: float, accel: float, timer=None) -> None:
        """Rebuild the neighbour lists (ghost set, cell sort) if they are due for this state,
        with the plate at `bottom`, moving down at `speed` (plate_motion)."""
        if not self.lists_due(bottom):
            return
        start = time.perf_counter()
        self._build_lists(bottom, speed, accel)
        if timer is not None:
            ti.sync()
            timer("grid", time.perf_counter() - start)
        overflow = int(self.lists.overflow[None])
        if overflow:
            lists = self.lists
            raise BlowUp(LIST_OVERFLOW, self.step_count, self.time, -1, None,
                         f" ({overflow} entries needed, {lists.rows * lists.width} held: {lists.width} a row"
                         f" for {lists.rows} rows)")
        self.bottom_at_build = bottom
        self.drift = 0.0
        self.lists_valid = True
        self.list_builds += 1

    def prepare_sorted(self) -> None:
        """Ghosts and sorted arrays for the current state (renderer, probes, count of pairs)."""
        motion = self.plate_motion(self.time)
        self.ensure_lists(*motion)
        self._prepare(*motion)

    def shepard_due(self) -> bool:
        """Does the next step apply the Shepard filter (every `time.shepard_every` steps)?"""
        return self.shepard_every > 0 and self.step_count > 0 and self.step_count % self.shepard_every == 0

    def step(self, timer=None) -> StepInfo:
        """Advance one time step; raise BlowUp if the new state is unphysical.

        With `timer`, the passes run as separate kernels and timer(phase, seconds) is called
        for each (the benchmark's split); the result is the same."""
        shepard = self.shepard_due()
        if self.probe_rows == self.probes.chunk:
            raise RuntimeError("probe buffer full: call take_probe_rows() every `chunk` steps")
        bottom, speed, accel = self.plate_motion(self.time)
        self.ensure_lists(bottom, speed, accel, timer)
        euler_step = int(self.restart_verlet or self.step_count % self.verlet_euler_every == 0)
        if self.lagged and self.restart_verlet:  # no carried rates: a sweep at state n supplies them
            self._prime(bottom, speed, accel, self.probe_rows, self._status)
        if timer is None:
            self._step(bottom, speed, accel, self.probe_rows, euler_step, bool(shepard), self._status)
        else:
            self._run_phases(bottom, speed, accel, self.probe_rows, euler_step, shepard, timer)
        self.restart_verlet = False
        read_start = time.perf_counter()
        status = self._status
        dt = float(status[STATUS_DT])
        # the lagged scheme's probes sample the half step (Eq. 9.5)
        self.probe_times.append(self.time + 0.5 * dt if self.lagged else self.time)
        self.probe_steps.append(self.step_count)
        self.probe_rows += 1
        self.drift = math.sqrt(float(status[STATUS_DRIFT2]))
        if status[STATUS_RETIRED]:
            self.lists_valid = False
        if timer is not None:
            timer("host", time.perf_counter() - read_start)
        if status[STATUS_FLAGS]:
            code, particle = int(status[STATUS_CODE]), int(status[STATUS_PARTICLE])
            position = self.particles.position.to_numpy()[particle] if particle >= 0 else None
            detail = ""
            if code == GHOST_OVERFLOW:
                detail = (f" ({int(self.particles.ghost_count[None])} needed, "
                          f"{self.particles.ghost_capacity} allocated)")
            raise BlowUp(code, self.step_count, self.time, particle, position, detail)
        self.time += dt
        self.step_count += 1
        return StepInfo(dt=dt)

    def take_probe_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Probe samples since the last call: times (n,) and pressures (n, n_probes).

        The plate map's rows of every `plate_map_every`-th step are kept for take_plate_maps()."""
        rows = self.probe_rows
        buffer = self.probes.take(self.probes.buffer.to_numpy()[:rows].astype(float)) if rows \
            else np.zeros((0, self.probes.n))
        values = buffer[:, : self.probes.n]
        if self.probes.map_points:
            for k, step in enumerate(self.probe_steps):
                if step % self.map_every == 0:
                    self._maps.append((self.probe_times[k], step, buffer[k, self.probes.n:].reshape(self.map_shape)))
        times = np.array(self.probe_times, dtype=float)
        self.probe_rows = 0
        self.probe_times = []
        self.probe_steps = []
        return times, values

    def take_plate_maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Plate maps gathered by take_probe_rows since the last call: times (m,), steps (m,)
        and gauge pressures (m, *plate_map) in Pa, indexed [map, x, y]."""
        maps, self._maps = self._maps, []
        if not maps:
            return np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, *self.map_shape))
        return (np.array([m[0] for m in maps]), np.array([m[1] for m in maps], dtype=np.int64),
                np.stack([m[2] for m in maps]))

    def memory_bytes(self) -> int:
        """Bytes of the fields this simulation allocated on the device."""
        real = 4 if self.real == ti.f32 else 8
        return (self.particles.memory_bytes() + self.grid.memory_bytes() + self.lists.memory_bytes()
                + sum(body.memory_bytes() for body in self.bodies)
                + real * self.dim * self.particles.n_fluid)  # position_at_build

    def counts(self) -> dict[str, int]:
        return dict(fluid=self.particles.n_fluid, ghosts=int(self.particles.ghost_count[None]),
                    retired=int(self.particles.retired_count[None]))
