"""Movies and stills: while simulating (`MovieHook`, a runner on_step callback) or from a
run file without simulating (`render_file`).

Movies go through imageio to the ffmpeg binary that imageio-ffmpeg ships (mp4, libx264,
yuv420p, so width and height are even); an output without a video suffix is a folder of
numbered PNG frames. Stills are PNGs named after the movie, `<stem>_t0.0100.png`.

Colour ranges (ranges.py): unless the user fixed one, a still's pressure range is that
frame's own, and a movie's follows the field smoothly from frame to frame; a still and a
movie frame of the same state are then drawn separately.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from taichi_sph.render.errors import RenderError, usage_error
from taichi_sph.render.frames import Renderer
from taichi_sph.render.options import FrameOptions
from taichi_sph.sph import levels

VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".mkv")
DEFAULT_FRAMES = 200  # frames in a movie of a whole run, when no interval is given


# -- where frames go ------------------------------------------------------------------------------

class MovieWriter:
    """An H.264 movie of uint8 (height, width, 3) frames at `fps`."""

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]):
        import imageio.v2 as imageio

        self.path = Path(path)
        self.size = tuple(size)
        self.count = 0
        _make_parent(self.path, "--movie")
        try:
            self.writer = imageio.get_writer(
                self.path, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
                macro_block_size=1,  # the size is even already; 16 would make imageio resize frames
                quality=7,  # imageio's 0..10 scale: libx264 crf 15, crisp colour edges
                ffmpeg_log_level="error")
        except Exception as exc:  # imageio raises plain exceptions for a missing ffmpeg or a bad path
            raise RenderError(f"{self.path}: cannot start the movie encoder ({exc})") from None

    def append(self, image: np.ndarray) -> None:
        if image.shape[:2] != (self.size[1], self.size[0]):
            raise ValueError(f"frame of {image.shape[1]}x{image.shape[0]} px in a {self.size[0]}x{self.size[1]} movie")
        self.writer.append_data(image)
        self.count += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


class PngFolder:
    """Numbered PNG frames, frame_000000.png, ... in a folder."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.count = 0
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise usage_error(f"--out {self.path}: cannot create the folder ({exc.strerror or exc})") from None

    def append(self, image: np.ndarray) -> None:
        write_png(self.path / f"frame_{self.count:06d}.png", image)
        self.count += 1

    def close(self) -> None:
        pass


def open_frames(out: str | Path, fps: float, size: tuple[int, int]):
    """A MovieWriter for a video file name, else a PngFolder."""
    out = Path(out)
    if out.suffix.lower() in VIDEO_SUFFIXES:
        return MovieWriter(out, fps, size)
    if out.suffix and not out.is_dir():
        raise usage_error(f"--out {out}: expected a movie file ({', '.join(VIDEO_SUFFIXES)}) "
                          "or a folder for PNG frames")
    return PngFolder(out)


def still_path(out: str | Path, t: float) -> Path:
    """Where the still at time t goes: beside a movie as <stem>_t0.0100.png, or in a frame folder."""
    out = Path(out)
    if out.suffix.lower() in VIDEO_SUFFIXES or out.suffix == ".h5":
        return out.with_name(f"{out.stem}_t{t:.4f}.png")
    return out / f"still_t{t:.4f}.png"


def write_png(path: Path, image: np.ndarray) -> None:
    import imageio.v2 as imageio

    _make_parent(path, "--out")
    imageio.imwrite(path, image)


class FrameCount:
    """`frame 12/200` on stderr as frames are made: redrawn in place on a terminal, else (a
    log file) a line each tenth of the frames. Quiet unless `enabled`."""

    LOG_EVERY = 0.1

    def __init__(self, total: int, enabled: bool, what: str = "frame", stream=None):
        self.total, self.enabled, self.what = max(int(total), 1), enabled, what
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.logged = 0

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        if self.terminal:
            self.stream.write(f"\r{self.what} {done}/{self.total}")
        else:
            marks = int(done / self.total / self.LOG_EVERY + 1e-9)
            if marks <= self.logged:
                return
            self.logged = marks
            self.stream.write(f"{self.what} {done}/{self.total}\n")
        self.stream.flush()

    def done(self) -> None:
        if self.enabled and self.terminal:
            self.stream.write("\n")


def _make_parent(path: Path, option: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise usage_error(f"{option} {path}: cannot create the folder {path.parent} ({exc.strerror or exc})") from None


# -- rendering while simulating ----------------------------------------------------------------------

class MovieHook:
    """runner.run(..., on_step=hook): a movie frame each time the simulated time passes the next
    multiple of `every_seconds`, and a PNG still the first time it passes each time in `stills`.

    The first call draws the state it finds (t = the first step's end, or a resumed run's
    start): frames are the states at the ends of steps, each labelled with its own time."""

    def __init__(self, sim, path: str | Path | None, fps: float = 25.0, size: tuple[int, int] = (1280, 720),
                 every_seconds: float | None = None, stills=(), options: FrameOptions | None = None,
                 still_base: str | Path | None = None, renderer: Renderer | None = None):
        options = options or FrameOptions()
        self.sim = sim
        # with resolution.levels the movie draws the finest level: the plate, its box and band
        self.renderer = renderer or Renderer(levels.finest(sim), replace(options, size=tuple(size)))
        self.path = Path(path) if path is not None else None
        self.movie = MovieWriter(self.path, fps, self.renderer.size) if self.path is not None else None
        self.movie_scale = self.renderer.pressure_scale(movie=True)
        self.every = every_seconds if every_seconds else sim.scene.time.end / DEFAULT_FRAMES
        self.next_frame: float | None = None  # set by the first call
        self.stills = sorted(float(t) for t in stills)
        base = still_base if still_base is not None else self.path
        if self.stills and base is None:
            raise usage_error("--stills: give --movie (stills are named after it) or an output file")
        self.still_base = Path(base) if base is not None else None
        self.written_stills: list[Path] = []

    @property
    def frames_written(self) -> int:
        return self.movie.count if self.movie is not None else 0

    def __call__(self, sim) -> None:
        t = sim.time
        image = None
        if self.movie is not None:
            if self.next_frame is None:
                self.next_frame = self.every * np.floor(t / self.every)
            if t >= self.next_frame:
                image = self.renderer.render(scale=self.movie_scale)
                self.movie.append(image)
                # one frame however many intervals this step jumped over
                self.next_frame += self.every * (np.floor((t - self.next_frame) / self.every) + 1)
                if self.movie_scale.needs_values:
                    image = None  # a still of this state gets its own range
        while self.stills and t >= self.stills[0]:
            wanted = self.stills.pop(0)
            if image is None:
                image = self.renderer.render()
            path = still_path(self.still_base, wanted)
            write_png(path, image)
            self.written_stills.append(path)

    def close(self) -> None:
        """Finish the movie; say which stills the run never reached."""
        if self.movie is not None:
            self.movie.close()
        if self.stills:
            missed = ", ".join(f"{t:g}" for t in self.stills)
            print(f"taichi-sph: no still for t = {missed} s: the run ended at t = {self.sim.time:.6g} s",
                  file=sys.stderr)
        self.renderer.close()


def movie_hook(sim, path, fps: float = 25.0, size: tuple[int, int] = (1280, 720), every_seconds: float | None = None,
               stills=(), **options) -> MovieHook:
    """A MovieHook; extra keywords are FrameOptions fields (mode, pressure_range, region, ...)."""
    return MovieHook(sim, path, fps=fps, size=size, every_seconds=every_seconds, stills=stills,
                     options=FrameOptions(size=tuple(size), **options))


# -- rendering a run file -----------------------------------------------------------------------------

def scene_from_run(run_file):
    """The Scene a run file was made from: its scene text and its --set overrides (as cli's --resume)."""
    from taichi_sph.config import scene as scene_mod

    overrides = json.loads(run_file.attrs.get("overrides", "[]"))
    source = run_file.scene_values.get("source") or run_file.attrs.get("scene_source")
    return scene_mod.from_dict(scene_mod.tomllib.loads(run_file.scene_text), overrides, text=run_file.scene_text,
                               source=str(source), base_dir=Path(str(source)).parent if source else None)


def load_frame(sim, frame: dict) -> None:
    """Put a stored frame's particles into the Simulation (the grid is rebuilt when drawing);
    of a levelled run's frame, the finest level's."""
    from taichi_sph.sph.particles import FLUID, RETIRED

    if "level" in frame:
        finest = np.asarray(frame["level"]) == 0
        frame = {k: (v[finest] if isinstance(v, np.ndarray) and v.shape[:1] == finest.shape else v)
                 for k, v in frame.items()}

    tag = np.where(np.asarray(frame["active"]) > 0, FLUID, RETIRED).astype(np.int32)
    sim.set_state(frame["position"], frame["velocity"], frame["density"], tag, time=float(frame["time"]),
                  step=int(frame.get("step", 0)))


def render_file(h5path: str | Path, out: str | Path, fps: float = 25.0, size: tuple[int, int] = (1280, 720),
                stills=(), arch: str = "cpu", options: FrameOptions | None = None, progress: bool = False) -> dict:
    """Re-render a run file's stored frames to a movie (or PNG folder) and stills, without simulating.

    Starts Taichi on `arch` at the file's precision (backend.init: a different backend than the
    current one resets Taichi). Returns {"frames": n, "out": path, "stills": [paths]}."""
    from taichi_sph.io.hdf5 import read_run
    from taichi_sph.platform import backend
    from taichi_sph.sph.solver import Simulation

    h5path = Path(h5path)
    if not h5path.exists():
        raise usage_error(f"render {h5path}: no such file")
    run_file = read_run(h5path)
    if not run_file.frame_keys:
        raise usage_error(f"render {h5path}: the file holds no particle frames")
    # a symmetric run's frames hold the whole tank (Simulation.frame mirrors the computed part),
    # so they are drawn on the whole scene; a levelled run's on its finest level's (its frames
    # hold that level's particles first: they are drawn, the plate's region)
    scene = scene_from_run(run_file).whole()
    if scene.levels > 1:
        scene = scene.level_scene(0)
    backend.init(arch, int(run_file.attrs.get("fp", 32)))
    options = replace(options or FrameOptions(), size=tuple(size))
    sink = open_frames(out, fps, options.resolved(scene).size)
    sim = Simulation(scene)
    stored = len(run_file.frame(0)["position"])
    if "level" in run_file.frame(0):
        stored = int(np.sum(run_file.frame(0)["level"] == 0))
    if stored != sim.particles.n_fluid:
        raise RenderError(f"render {h5path}: its frames hold {stored} particles but its scene and overrides "
                          f"make {sim.particles.n_fluid}; the file's scene record is incomplete")
    times = run_file.frame_times()
    wanted = {i: [] for i in range(len(times))}
    for t in sorted(stills):  # each still from the stored frame nearest its time
        wanted[int(np.argmin(np.abs(times - t)))].append(t)
    written = []
    count = FrameCount(len(times), progress)
    with Renderer(sim, options) as renderer:
        movie_scale = renderer.pressure_scale(movie=True)
        try:
            for i in range(len(times)):
                load_frame(sim, run_file.frame(i))
                image = renderer.render(scale=movie_scale)
                sink.append(image)
                if wanted[i] and movie_scale.needs_values:
                    image = renderer.render()  # the still's own range
                for t in wanted[i]:
                    path = still_path(out, t)
                    write_png(path, image)
                    written.append(path)
                count.update(i + 1)
        finally:
            sink.close()
            count.done()
    return dict(frames=sink.count, out=str(out), stills=[str(p) for p in written])
