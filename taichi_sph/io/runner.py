"""The run loop: scene -> simulation -> recorder, with progress, frames and a summary.

Data flows one way: the runner steps the Simulation and hands what it produced to the
Recorder (and to optional frame callbacks such as the movie writer); nothing downstream
reaches back into the solver.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time as clock
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_sph.errors import UsageError
from taichi_sph.io.hdf5 import Recorder
from taichi_sph.platform import awake
from taichi_sph.sph import levels
from taichi_sph.sph.solver import BlowUp, Simulation
from taichi_sph.units import duration


class Interrupted(RuntimeError):
    """SIGINT or SIGTERM arrived; the file was flushed and closed."""


@dataclass
class Summary:
    scene: str
    out: str
    fluid: int
    ghosts: int
    retired: int
    steps: int
    simulated_time: float
    wall_time: float
    compile_time: float
    particle_steps_per_s: float
    peaks: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (Pa, s)
    status: str = "complete"
    cpus_kept_awake: int = 0  # spinners that ran (awake.py)

    def lines(self) -> list[str]:
        out = [f"{self.scene}: {self.status}, {self.steps} steps to t = {self.simulated_time:.6g} s",
               f"  particles: {self.fluid} fluid, {self.ghosts} ghosts at the end, {self.retired} retired",
               f"  wall time {self.wall_time:.2f} s (+ {self.compile_time:.2f} s compiling), "
               f"{self.steps / max(self.wall_time, 1e-9):.1f} steps/s, "
               f"{self.particle_steps_per_s:.3g} particle-steps/s"
               + (f" ({self.cpus_kept_awake} idle CPUs kept awake)" if self.cpus_kept_awake else "")]
        for name, (p, t) in self.peaks.items():
            out.append(f"  peak {name}: {p / 1e5:.3f} bar ({p:.4g} Pa) at t = {t:.6g} s")
        out.append(f"  output: {self.out}")
        return out


class Progress:
    """A run's progress on stderr: simulated time, steps/s and the ETA.

    On a terminal, one line redrawn in place with a bar, at most every BAR_INTERVAL_S. Else
    (a log file, a pipe, a batch or cluster job's output) a plain line each time the simulated
    time passes another LOG_EVERY of the run, so the log shows how far a run got and how
    fast: the 20 lines of a whole run, however long. Steps/s and the ETA are those since the
    previous line (or redraw), not since the start, because the first few steps also compile
    kernels; the elapsed time counts from the end of the first step (the summary gives the
    compile time and the whole run's mean rate).

    tqdm was considered: it redraws one line with carriage returns on a file too, which a log
    shows as one long line, and it has no mode that writes a line every few percent; the bar
    here is the few lines that do both."""

    BAR_INTERVAL_S = 0.5
    LOG_EVERY = 0.05  # of the run's simulated time between log lines

    def __init__(self, end: float, enabled: bool, stream=None, name: str = ""):
        self.end = end
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.name = name
        self.start: float | None = None  # wall clock at the first update (the end of the first step)
        self.previous: tuple[float, float, int] | None = None  # (wall clock, t, steps) of the last line
        self.last_draw = -np.inf
        self.logged = 0  # LOG_EVERY marks written so far
        self.drawn = False

    def update(self, t: float, steps: int) -> None:
        if not self.enabled:
            return
        now = clock.perf_counter()
        if self.previous is None:
            self.start, self.previous = now, (now, t, steps)
        frac = min(t / self.end, 1.0) if self.end > 0 else 1.0
        if self.terminal:
            if now - self.last_draw >= self.BAR_INTERVAL_S:
                self.last_draw = now
                rate, eta, _ = self._rates(now, t, steps)
                bar = "#" * int(30 * frac)
                self.stream.write(f"\r[{bar:<30}] t = {t:.5f}/{self.end:g} s  {rate:7.1f} steps/s"
                                  f"  ETA {duration(eta):>10} ")
                self.stream.flush()
                self.drawn = True
            return
        marks = int(np.floor(frac / self.LOG_EVERY + 1e-9))
        if marks > self.logged:
            self.logged = marks
            rate, eta, elapsed = self._rates(now, t, steps)
            label = f"{self.name}: " if self.name else ""
            self.stream.write(f"{label}{100 * frac:3.0f} %  t = {t:.5f}/{self.end:g} s  {rate:.1f} steps/s  "
                              f"elapsed {duration(elapsed)}  ETA {duration(eta)}\n")
            self.stream.flush()

    def _rates(self, now: float, t: float, steps: int) -> tuple[float, float, float]:
        """(steps/s, ETA in s) since the previous line, and the elapsed s since the first step;
        NaN where not yet known. Makes (now, t, steps) the previous line."""
        wall0, t0, steps0 = self.previous
        self.previous = (now, t, steps)
        span = now - wall0
        rate = (steps - steps0) / span if span > 0 else float("nan")
        eta = max(span * (self.end - t) / (t - t0), 0.0) if t > t0 and span > 0 else float("nan")
        return rate, eta, now - self.start

    def done(self) -> None:
        if self.enabled and self.terminal and self.drawn:
            self.stream.write("\n")
            self.stream.flush()


INTERRUPT_ENV = "TAICHI_SPH_INTERRUPT_AT_STEP"


def interrupt_step() -> int | None:
    """$TAICHI_SPH_INTERRUPT_AT_STEP: the step after which the run sends itself a SIGINT.

    For tests of interrupt and resume: the signal goes through the same handler as a user's
    Ctrl-C, at a known step instead of whenever a signal from outside happens to arrive.
    Unset or empty: never.
    """
    text = os.environ.get(INTERRUPT_ENV, "").strip()
    if not text:
        return None
    if not text.isdigit() or int(text) < 1:
        raise UsageError(f"${INTERRUPT_ENV} = {text!r}: expected a step number >= 1")
    return int(text)


class _StopFlag:
    """Set by SIGINT/SIGTERM; the loop stops between steps, never inside a write."""

    def __init__(self):
        self.signal_name = ""

    def __call__(self, signum, frame):
        self.signal_name = signal.Signals(signum).name


def run(scene, out: str | Path, *, force: bool = False, resume: bool = False, progress: bool = True,
        on_step: Callable[[Simulation], None] | None = None, sim: Simulation | None = None,
        overrides: list[str] = ()) -> Summary:
    """Simulate `scene` to scene.time.end, writing `out`; return the closing summary.

    on_step, if given, is called after every step (the renderer uses it for movie frames).
    Raises BlowUp (file closed with the reason) or Interrupted (file flushed, resumable);
    $TAICHI_SPH_INTERRUPT_AT_STEP interrupts it at a given step (interrupt_step).
    """
    out = Path(out)
    interrupt_at = interrupt_step()
    compile_start = clock.perf_counter()
    sim, recorder = _open(scene, out, sim, force=force, resume=resume, overrides=overrides)
    frames = FrameClock(scene.output.frame_every, scene.output.frame_times, sim.time)
    if not resume:
        recorder.write_frame()
    stop = _StopFlag()
    previous = _catch_signals(stop)
    bar = Progress(scene.time.end, progress, name=scene.info.name)
    peaks: dict[str, tuple[float, float]] = {}
    steps_at_start = sim.step_count
    compile_time = 0.0
    loop_start = None
    try:
        while sim.time < scene.time.end:
            sim.step()
            if loop_start is None:  # the first step compiles the kernels
                loop_start = clock.perf_counter()
                compile_time = loop_start - compile_start
            _record_step(sim, recorder, peaks, frames)
            if on_step is not None:
                on_step(sim)
            bar.update(sim.time, sim.step_count - steps_at_start)
            if sim.step_count == interrupt_at:
                signal.raise_signal(signal.SIGINT)  # the handler has run when this returns
            if stop.signal_name:
                raise Interrupted(stop.signal_name)
        _record_end(sim, recorder, peaks)
        status = "complete"
    except BlowUp as exc:
        bar.done()
        _flush_probes(sim, recorder, peaks)
        recorder.close(f"failed: {exc}", failure_step=exc.step, failure_time=exc.time)
        raise
    except (Interrupted, KeyboardInterrupt) as exc:
        bar.done()
        _flush_probes(sim, recorder, peaks)
        recorder.write_checkpoint()
        recorder.close("interrupted", interrupted_at=sim.time)
        raise Interrupted(f"{exc}: stopped at t = {sim.time:.6g} s (step {sim.step_count}); "
                          f"continue with --resume {out}") from None
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    bar.done()
    wall = (clock.perf_counter() - loop_start) if loop_start is not None else 0.0
    return _close_complete(scene, out, sim, recorder, peaks, status, steps=sim.step_count - steps_at_start,
                           wall=wall, compile_time=compile_time)


def _open(scene, out: Path, sim: Simulation | None, *, force: bool, resume: bool,
          overrides: list[str]) -> tuple[Simulation, Recorder]:
    """The run's Simulation (`sim`, else a new one of `scene`), its state from the checkpoint
    in `out` when resuming, and the Recorder of `out`; a new file records the overrides."""
    sim = sim or levels.simulation(scene)
    if resume:
        load_checkpoint(sim, out)
    recorder = Recorder(out, scene, sim, force=force, resume=resume)
    if not resume:
        recorder.file.attrs["overrides"] = json.dumps(list(overrides))
    return sim, recorder


def _catch_signals(stop: _StopFlag) -> dict:
    """Make `stop` the handler of SIGINT and SIGTERM; the handlers it replaced, to put back.

    Python takes signal handlers only in the main thread; elsewhere (a thread of a caller's
    own) the run stops on KeyboardInterrupt alone, and nothing is replaced."""
    main_thread = threading.current_thread() is threading.main_thread()
    return {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)} if main_thread else {}


def _flush_probes(sim: Simulation, recorder: Recorder, peaks: dict[str, tuple[float, float]]) -> None:
    """The probe rows (and plate maps) buffered on the device to the file; each probe's peak
    so far in `peaks` (name -> (Pa, s))."""
    times, values = sim.take_probe_rows()
    recorder.append_probes(times, values)
    if sim.probes.map_points:
        recorder.append_plate_maps(*sim.take_plate_maps())
    for k, name in enumerate(sim.probes.names):
        if len(times):
            i = int(np.argmax(values[:, k]))
            if name not in peaks or values[i, k] > peaks[name][0]:
                peaks[name] = (float(values[i, k]), float(times[i]))


class FrameClock:
    """When the particle frames fall due: every output.frame_every of simulated time after `start`
    (none with 0), and at each of output.frame_times after it, each at the first step at or past it."""

    def __init__(self, every: float, times: tuple[float, ...], start: float):
        self.every = every
        self.next_regular = (start + every) if every > 0 else np.inf
        self.extra = sorted(t for t in times if t > start)

    def due(self, time: float) -> bool:
        """Is a frame due at `time`? If so, the clock moves past it."""
        due = False
        if time >= self.next_regular:
            self.next_regular += self.every * max(1, np.floor((time - self.next_regular) / self.every) + 1)
            due = True
        while self.extra and time >= self.extra[0]:
            self.extra.pop(0)
            due = True
        return due


def _record_step(sim: Simulation, recorder: Recorder, peaks: dict, frames: FrameClock) -> None:
    """After a step: the probe rows to the file when their buffer is full, and the probes and a
    frame when one falls due."""
    if sim.probe_rows == sim.probes.chunk:
        _flush_probes(sim, recorder, peaks)
    if frames.due(sim.time):
        _flush_probes(sim, recorder, peaks)
        recorder.write_frame()


def _record_end(sim: Simulation, recorder: Recorder, peaks: dict) -> None:
    """At the end time: the last probe rows, and a frame of the last step unless the last frame is of it."""
    _flush_probes(sim, recorder, peaks)
    if recorder.frame_count == 0 or \
            recorder.file["frames"][f"{recorder.frame_count - 1:06d}"].attrs["step"] != sim.step_count:
        recorder.write_frame()


def _close_complete(scene, out: Path, sim: Simulation, recorder: Recorder, peaks: dict, status: str, *,
                    steps: int, wall: float, compile_time: float) -> Summary:
    """The summary of a run that reached its end (`steps` steps in `wall` seconds after the
    first), and the file closed with it."""
    counts = sim.counts()
    summary = Summary(scene=scene.info.name, out=str(out), fluid=counts["fluid"], ghosts=counts["ghosts"],
                      retired=counts["retired"], steps=steps, simulated_time=sim.time, wall_time=wall,
                      compile_time=compile_time,
                      particle_steps_per_s=counts["fluid"] * max(steps - 1, 0) / max(wall, 1e-9),
                      peaks=peaks, status=status, cpus_kept_awake=awake.running())
    recorder.close(status, steps=sim.step_count, wall_time=wall, particle_steps_per_s=summary.particle_steps_per_s,
                   retired=counts["retired"])
    return summary


def execute(scene, out: str | Path, *, arch: str = "cpu", fp: int = 32, keep_awake: str = "off",
            force: bool = False, resume: bool = False, progress: bool = True, overrides: list[str] = (),
            make_hook: Callable[[Simulation], object] | None = None) -> Summary:
    """The one way a scene is run, for `taichi-sph run` and `taichi_sph.run` alike: start the
    backend (platform.awake.start_backend: Taichi on `arch` with `fp`-bit floats, and the
    spinners `keep_awake` asks for), build the Simulation, and run it to `out` (run above).

    make_hook(sim), if given, returns the per-step callback (the movie writer) or None; the
    callback's close() is called after the run however it ends. Raises what run raises."""
    awake.start_backend(arch, fp, keep_awake)
    sim = levels.simulation(scene)
    hook = make_hook(sim) if make_hook is not None else None
    try:
        return run(scene, out, force=force, resume=resume, progress=progress, overrides=overrides, sim=sim,
                   on_step=hook)
    finally:
        if hook is not None:
            hook.close()  # finishes the movie, also after a blow-up or an interruption


def load_checkpoint(sim: Simulation, path: Path) -> None:
    import h5py
    with h5py.File(path, "r") as f:
        if "checkpoint" not in f:
            raise RuntimeError(f"--resume {path}: the file holds no checkpoint")
        g = f["checkpoint"]
        # Verlet's state n-1, and the state the neighbour lists were built from
        previous = {k: g[k][...] for k in ("velocity_prev", "density_prev", "position_at_build", "bottom_at_build")
                    if k in g}
        sim.set_state(g["position"][...], g["velocity"][...], g["density"][...], g["tag"][...],
                      time=float(g.attrs["time"]), step=int(g.attrs["step"]), **previous)
