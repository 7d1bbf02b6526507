"""`taichi-sph bench`: speed of the step on this machine, split by phase.

A named case (a scene from scenes/, optionally at another dx) runs a warm-up (kernel
compilation is timed separately; the warm-up lasts until every kernel variant, the filtered
steps' included, has run once), then a fixed number of production steps (one fused
kernel launch each), then the same number again with each pass as its own kernel and a
device sync around it, which gives the time split. Reported: particles (fluid, ghost),
mean neighbours, steps/s, particle-steps/s (fluid particles x steps / wall time), the
phase split, and memory (host peak RSS; device memory as the bytes of the fields allocated,
which is what the backend holds for the particles and the grid).

With `yardstick`, a plain WCSPH loop on the same lattice (yardstick.py) runs in the same
process, its blocks of BLOCK steps alternating with the solver's (the solver first in even
blocks, the yardstick first in odd ones), and the result holds both figures and their
ratio: a speed that compares across machines, since both loops meet the same CPU and load.
"""

from __future__ import annotations

import resource
import time as clock
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from taichi_sph.config import catalogue
from taichi_sph.errors import SceneError

BLOCK = 10  # steps per timed block
# the list build, the step's passes in their order (solver.STEP_PASSES), the host's share
# (and with resolution.levels, the bands' coupling: sph/levels.py)
PHASES = ("grid", "ghosts", "gather", "shepard", "rates", "probes", "integrate", "levels", "host", "output")


@dataclass
class BenchResult:
    case: str
    arch: str
    arch_started: str
    fp: int
    dx: float
    schedule: str  # the pair schedule (sph/fluid.py): the backend's default, or --schedule
    fluid: int
    ghosts: int
    mean_neighbours: float
    steps: int
    compile_s: float
    warmup_steps: int  # at least --warmup: the warm-up also runs each kernel variant once
    wall_s: float
    steps_per_s: float
    particle_steps_per_s: float
    # this machine's speed varies with what else its host runs: the fastest block of
    # BLOCK steps shows what the step costs undisturbed, beside the mean above
    fastest_block_step_s: float = 0.0
    fastest_block_particle_steps_per_s: float = 0.0
    skin_over_dx: float = 0.0
    steps_per_list_build: float = 0.0  # in the timed steps (both runs): how long the lists lasted
    phase_s: dict[str, float] = field(default_factory=dict)  # per step, seconds
    phase_total_s: float = 0.0  # sum of the phases, per step
    phased_step_s: float = 0.0  # wall time per step of the split run (phases + what glues them)
    host_peak_rss_mb: float = 0.0
    device_field_mb: float = 0.0
    device_bytes_per_particle: float = 0.0
    cpus_kept_awake: int = 0  # spinners that ran during the timing (awake.py)
    # CPU seconds of this process (all its threads) per timed step: the work, which other
    # jobs on the machine disturb less than the wall time
    cpu_s_per_step: float = 0.0
    # with --yardstick: the plain loop's figures, timed in blocks alternating with the solver's,
    # and the solver's over the plain loop's (mean and fastest block)
    yardstick_compile_s: float | None = None
    yardstick_particle_steps_per_s: float | None = None
    yardstick_fastest_block_particle_steps_per_s: float | None = None
    over_yardstick: float | None = None
    fastest_block_over_yardstick: float | None = None
    yardstick_cpu_s_per_step: float | None = None
    cpu_over_yardstick: float | None = None  # the yardstick's CPU seconds per step over the solver's
    # with --profile: Taichi's kernel profiler table over the timed steps (and the yardstick's)
    kernel_profile: str | None = None

    def lines(self) -> list[str]:
        awake = f"; {self.cpus_kept_awake} idle CPUs kept awake" if self.cpus_kept_awake else ""
        out = [f"case {self.case} on {self.arch} ({self.arch_started}), f{self.fp}, dx = {self.dx:g} m, "
               f"{self.schedule} pair schedule{awake}",
               f"  particles: {self.fluid} fluid, {self.ghosts} ghosts; {self.mean_neighbours:.1f} neighbours each",
               f"  neighbour lists: skin {self.skin_over_dx:g} dx, rebuilt every {self.steps_per_list_build:.1f} steps",
               f"  compile {self.compile_s:.2f} s, {self.warmup_steps} warm-up steps; "
               f"{self.steps} steps in {self.wall_s:.3f} s: "
               f"{self.steps_per_s:.1f} steps/s, {self.particle_steps_per_s:.3g} particle-steps/s",
               f"  fastest block of {BLOCK} steps: {1e3 * self.fastest_block_step_s:.3f} ms per step, "
               f"{self.fastest_block_particle_steps_per_s:.3g} particle-steps/s",
               f"  split per step (separate kernels, synced): phases {1e3 * self.phase_total_s:.3f} ms "
               f"of {1e3 * self.phased_step_s:.3f} ms per split step:"]
        for name in PHASES:
            if name in self.phase_s:
                share = self.phase_s[name] / self.phase_total_s if self.phase_total_s else 0
                out.append(f"    {name:<10} {1e3 * self.phase_s[name]:8.3f} ms  {100 * share:5.1f} %")
        if self.over_yardstick is not None:
            steady = self.particle_steps_per_s / self.fastest_block_particle_steps_per_s
            plain_steady = self.yardstick_particle_steps_per_s / self.yardstick_fastest_block_particle_steps_per_s
            out += [f"  yardstick (a plain WCSPH loop, alternating blocks with the above; compile "
                    f"{self.yardstick_compile_s:.2f} s): {self.yardstick_particle_steps_per_s:.3g} particle-steps/s, "
                    f"fastest block {self.yardstick_fastest_block_particle_steps_per_s:.3g}",
                    f"  over the yardstick: {self.over_yardstick:.2f}x mean, "
                    f"{self.fastest_block_over_yardstick:.2f}x fastest block, {self.cpu_over_yardstick:.2f}x "
                    f"in CPU time ({1e3 * self.cpu_s_per_step:.2f} against "
                    f"{1e3 * self.yardstick_cpu_s_per_step:.2f} ms per step)",
                    f"  mean over fastest block: {steady:.2f}, the yardstick's {plain_steady:.2f} "
                    f"(what the machine's other jobs take from both)"]
        if self.kernel_profile:
            out += ["  kernel profiler, the timed steps (a task is one parallel or serial loop of a kernel):",
                    self.kernel_profile]
        out.append(f"  memory: host peak {self.host_peak_rss_mb:.0f} MB; device fields {self.device_field_mb:.1f} MB "
                   f"({self.device_bytes_per_particle:.0f} B per fluid particle)")
        return out


def resolve_case(case: str) -> Path:
    """A shipped scene's name or a .toml path."""
    if Path(case).suffix == ".toml":
        return Path(case)
    try:
        return catalogue.resolve(case)
    except SceneError:
        raise SceneError(f"--case {case!r}: no such case; expected one of "
                         f"{', '.join(catalogue.names())} or a .toml path") from None


def run_bench(case: str, *, dx: float | None = None, steps: int = 200, warmup: int = 20,
              overrides: list[str] = (), yardstick: bool = False, schedule: str | None = None,
              profile: bool = False) -> BenchResult:
    """Benchmark `case` on the current backend (call backend.init first); `schedule` the
    pair schedule (None: the backend's, striped on a CPU, full on a GPU)."""
    import taichi as ti

    from taichi_sph.config import scene as scene_mod
    from taichi_sph.platform import awake, backend

    if steps < 1 or warmup < 1:
        raise SceneError(f"--steps {steps} / --warmup {warmup}: expected at least 1 each")
    extra = list(overrides) + ([f"resolution.dx={dx}"] if dx is not None else [])
    # the benchmark measures the step, not the end time: make sure the run is long enough
    s = scene_mod.load(resolve_case(case), extra)
    if yardstick and s.levels > 1:
        raise SceneError(f"--yardstick with resolution.levels = {s.levels}: the yardstick is one plain loop at one "
                         "spacing; expected resolution.levels = 1 for it (the levelled speed is in the other figures)")
    be = backend.current()

    sim, compile_s = _compiled(s, schedule)
    warm_steps = _warm_up(sim, warmup)
    plain, yardstick_compile_s = _warm_yardstick(s, warmup) if yardstick else (None, None)

    if profile:
        ti.profiler.clear_kernel_profiler_info()
    builds_before = sim.list_builds
    solver_blocks, plain_blocks = _timed_blocks(sim, plain, steps)
    wall, fastest = _wall_and_fastest(solver_blocks)
    cpu_per_step = sum(b[2] for b in solver_blocks) / steps
    kernel_profile = _profiler_table() if profile else None
    if plain is not None and not plain.finite():
        raise RuntimeError("the yardstick's state is no longer finite")

    per_step, output, phased_wall = _split_run(sim, s, steps)

    builds_in_timed_steps = sim.list_builds - builds_before
    counts = sim.counts()
    neighbours = sim.mean_neighbours()
    field_bytes = sim.memory_bytes()
    return BenchResult(
        case=s.info.name if Path(case).suffix != ".toml" else str(case), arch=be.arch, arch_started=be.started,
        fp=be.fp, dx=s.resolution.dx, schedule="striped" if sim.fluid.striped else "full",
        fluid=counts["fluid"], ghosts=counts["ghosts"],
        skin_over_dx=s.resolution.skin_over_dx,
        steps_per_list_build=2 * steps / max(builds_in_timed_steps, 1),
        mean_neighbours=neighbours, steps=steps, compile_s=compile_s, warmup_steps=warm_steps, wall_s=wall,
        steps_per_s=steps / wall,
        particle_steps_per_s=counts["fluid"] * steps / wall, fastest_block_step_s=fastest,
        fastest_block_particle_steps_per_s=counts["fluid"] / fastest, phase_s={**per_step, "output": output},
        phase_total_s=sum(per_step.values()) + output, phased_step_s=phased_wall / steps + output,
        host_peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        device_field_mb=field_bytes / 2 ** 20, device_bytes_per_particle=field_bytes / counts["fluid"],
        cpus_kept_awake=awake.running(), cpu_s_per_step=cpu_per_step, kernel_profile=kernel_profile,
        **(_yardstick_fields(counts["fluid"], steps, wall, fastest, cpu_per_step, plain_blocks, yardstick_compile_s)
           if plain is not None else {}))


def _compiled(s, schedule: str | None):
    """The Simulation of scene `s` after its first (fused) step, and the seconds that took:
    the compilation."""
    import taichi as ti

    from taichi_sph.sph import levels

    start = clock.perf_counter()
    sim = levels.simulation(s, schedule=schedule)
    sim.step()  # compiles the fused step
    ti.sync()
    return sim, clock.perf_counter() - start


def _warm_up(sim, warmup: int) -> int:
    """Warm up after the first step; the number of warm-up steps, that one included.

    Each kernel compiles on its first use, and a step with the Shepard filter is its own
    kernel: warm up for `warmup` steps and at least until one fused step and one split
    step (the phase kernels) have filtered, so that no compilation falls in the timing."""
    import taichi as ti

    filtered = {"fused": sim.shepard_every <= 0, "split": sim.shepard_every <= 0}
    warm_steps = 1
    while warm_steps < warmup or not filtered["fused"]:
        filtered["fused"] |= sim.shepard_due()
        _step(sim)
        warm_steps += 1
    while True:
        filtered["split"] |= sim.shepard_due()
        _step(sim, timer=lambda *_: None)
        warm_steps += 1
        if filtered["split"]:
            break
    ti.sync()
    return warm_steps


def _warm_yardstick(s, warmup: int):
    """The yardstick on scene `s`'s lattice after its first step and `warmup` more, and the
    seconds its first step took (the compilation)."""
    import taichi as ti

    from taichi_sph.studies import yardstick as yardstick_mod

    start = clock.perf_counter()
    plain = yardstick_mod.for_scene(s)
    plain.step()  # compiles
    ti.sync()
    compile_s = clock.perf_counter() - start
    for _ in range(warmup):
        plain.step()
    return plain, compile_s


def _timed_blocks(sim, plain, steps: int) -> tuple[list, list]:
    """Time `steps` fused steps in blocks (_blocks), alternating each with a block of the
    yardstick `plain` where there is one (the solver first in even blocks, the yardstick in odd
    ones); the (steps, wall seconds, CPU seconds) of each solver block and each yardstick block."""
    solver_blocks, plain_blocks = [], []
    for block, size in enumerate(_blocks(steps)):
        if plain is not None and block % 2 == 1:
            plain_blocks.append((size, *_timed_block(plain.step, size)))
        solver_blocks.append((size, *_timed_block(lambda: _step(sim), size)))
        if plain is not None and block % 2 == 0:
            plain_blocks.append((size, *_timed_block(plain.step, size)))
    return solver_blocks, plain_blocks


def _split_run(sim, s, steps: int) -> tuple[dict[str, float], float, float]:
    """`steps` split steps (each pass its own kernel, timed): the seconds per step of each
    phase, the output's share per step, and the split run's wall seconds."""
    import taichi as ti

    phase = defaultdict(float)
    # the transfers' kernels compile on their first call: compile them before timing them
    sim.take_probe_rows()
    sim.frame()

    def timer(name, seconds):
        phase[name] += seconds

    start = clock.perf_counter()
    for _ in range(steps):
        _step(sim, timer=timer)
    ti.sync()
    phased_wall = clock.perf_counter() - start
    # output: what the run loop adds per step, the probe transfer (amortised over a chunk)
    # and one particle frame copied to the host every frame interval
    start = clock.perf_counter()
    sim.take_probe_rows()
    probe_copy = clock.perf_counter() - start
    start = clock.perf_counter()
    sim.frame()
    frame_copy = clock.perf_counter() - start
    dt = s.acoustic_dt
    steps_per_frame = max(1.0, s.output.frame_every / dt) if s.output.frame_every > 0 else np.inf
    per_step = {k: v / steps for k, v in phase.items()}
    output = probe_copy / min(steps, sim.probes.chunk) + frame_copy / steps_per_frame
    return per_step, output, phased_wall


def _yardstick_fields(fluid, steps, wall, fastest, cpu_per_step, plain_blocks, compile_s) -> dict:
    plain_wall, plain_fastest = _wall_and_fastest(plain_blocks)
    plain_cpu_per_step = sum(b[2] for b in plain_blocks) / steps
    rate, fastest_rate = fluid * steps / plain_wall, fluid / plain_fastest
    return dict(yardstick_compile_s=compile_s, yardstick_particle_steps_per_s=rate,
                yardstick_fastest_block_particle_steps_per_s=fastest_rate,
                over_yardstick=(fluid * steps / wall) / rate,
                fastest_block_over_yardstick=(fluid / fastest) / fastest_rate,
                yardstick_cpu_s_per_step=plain_cpu_per_step, cpu_over_yardstick=plain_cpu_per_step / cpu_per_step)


def _profiler_table() -> str:
    """Taichi's kernel profiler table (it prints it), as text."""
    import contextlib
    import io

    import taichi as ti

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        ti.profiler.print_kernel_profiler_info("count")
    return text.getvalue().rstrip()


def _wall_and_fastest(blocks) -> tuple[float, float]:
    """Total wall seconds of (steps, wall, CPU seconds) blocks, and the step time of the fastest
    full block (the mean step when no block is full)."""
    wall = sum(seconds for _, seconds, _ in blocks)
    full = [seconds / size for size, seconds, _ in blocks if size == BLOCK]
    return wall, min(full) if full else wall / sum(size for size, _, _ in blocks)


def _blocks(steps: int):
    """Sizes of the timed blocks: BLOCK steps each, the remainder last."""
    full, rest = divmod(steps, BLOCK)
    return [BLOCK] * full + ([rest] if rest else [])


def _timed_block(step, size: int) -> tuple[float, float]:
    """Wall and CPU seconds (this process's threads) for `size` calls of step(), from a synced
    device to a synced device."""
    import taichi as ti

    ti.sync()
    start, cpu_start = clock.perf_counter(), clock.process_time()
    for _ in range(size):
        step()
    ti.sync()
    return clock.perf_counter() - start, clock.process_time() - cpu_start


def _step(sim, timer=None):
    if sim.probe_rows == sim.probes.chunk:
        sim.take_probe_rows()
    sim.step(timer=timer)


def as_dict(result: BenchResult) -> dict:
    return asdict(result)
